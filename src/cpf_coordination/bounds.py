"""The bounds on the estimation error that the protocols guarantee, step by step.

`Eq21Window`: one delayed link's discrete eq. (21) bound, and whether eq. (21)'s assumptions
hold (no loss; the post-reset value of the error below the threshold, as the paper requires).
`HeldCopyBound`: with no delay, what the neighbours hold at t_k is the estimator as it stood
after step k-1. Definitions: docs/coordination.md, "What the neighbours hold".
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

__all__ = ["EQ21_HOLDS", "EQ21_POST_RESET", "EQ21_LOSS", "Eq21Window", "HeldCopyBound"]

# why a bound may not hold: eq. (21)'s assumptions are met, or not (and which one)
EQ21_HOLDS, EQ21_POST_RESET, EQ21_LOSS = 0, 1, 2


@dataclass
class Eq21Window:
    """|gamma_tilde(t_k)| <= max eps + sum of |gamma_tilde(t_m) - gamma_tilde(t_(m-1))| over
    the last `steps` steps: it holds while every busy period (send to switch) is shorter than
    the window and the estimate a switch installs is within its threshold (S < 1)."""

    steps: int
    variation: deque = field(default_factory=deque)
    thresholds: deque = field(default_factory=deque)
    last_error: float = 0.0
    assumption: int = EQ21_HOLDS

    def observe(self, error: float, eps: float) -> float:
        """The bound at this step, given the error after the step's decision."""
        self.variation.append(abs(error - self.last_error))
        self.thresholds.append(eps)
        self.last_error = error
        if len(self.variation) > self.steps:
            self.variation.popleft()
            self.thresholds.popleft()
        return max(self.thresholds) + sum(self.variation)

    def classify(self, *, index: float, idle: bool, switched: bool, timed_out: bool) -> int:
        """Track eq. (21)'s assumptions: a lost packet or echo, or a switch to an estimate
        already over its threshold, puts the link outside them until it is idle again with
        S < 1."""
        if timed_out:
            self.assumption = EQ21_LOSS
        elif switched and index >= 1.0 and self.assumption == EQ21_HOLDS:
            self.assumption = EQ21_POST_RESET
        elif idle and index < 1.0:
            self.assumption = EQ21_HOLDS
        return self.assumption


@dataclass
class HeldCopyBound:
    """No delay: the bound on what the neighbours hold at t_k, eps(t_(k-1)) + the copy's
    drift over the step, since the copy is this agent's estimator after step k-1 and
    |error| < eps(t_(k-1)) held then."""

    previous_error: float = 0.0
    previous_eps: float | None = None        # None before step 0: the copies are the priors

    def bound(self, held_error: float, eps: float) -> float:
        """`held_error`: the old estimator's error at t_k, before this step's decision."""
        eps_before = eps if self.previous_eps is None else self.previous_eps
        return eps_before + abs(held_error - self.previous_error)

    def after_decision(self, error: float, eps: float) -> None:
        self.previous_error, self.previous_eps = error, eps
