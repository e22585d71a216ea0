"""Burst loss: the Gilbert-Elliott two-state channel, one seeded chain per link direction.

A direction is in state good or bad; before each frame on it the chain steps once (good -> bad
with p_good_bad, bad -> good with p_bad_good), then the frame is lost with the loss probability
of the state it is in. Every link medium (the delay models and the acoustic channel) uses it.
Stationary distribution and long-run loss: docs/acoustic.md, "Burst loss".
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["GilbertElliott", "BurstChannel"]


@dataclass(frozen=True)
class GilbertElliott:
    """The parameters of a Gilbert-Elliott chain (probabilities per frame)."""

    p_good_bad: float
    p_bad_good: float
    loss_good: float = 0.0
    loss_bad: float = 1.0

    @property
    def bad_fraction(self) -> float:
        """Stationary probability of the bad state, p_gb / (p_gb + p_bg)."""
        total = self.p_good_bad + self.p_bad_good
        return self.p_good_bad / total if total > 0 else 0.0

    @property
    def stationary_loss(self) -> float:
        """Long-run fraction of frames lost: pi_good loss_good + pi_bad loss_bad."""
        bad = self.bad_fraction
        return (1.0 - bad) * self.loss_good + bad * self.loss_bad


class BurstChannel:
    """One direction's chain: its state and its own seeded generator (starts in good)."""

    def __init__(self, params: GilbertElliott, seed: list[int]):
        self.params = params
        self.bad = False
        self._rng = np.random.default_rng(seed)

    def lose(self) -> bool:
        """Step the chain for one frame, then draw whether the frame is lost (two draws)."""
        p = self.params
        u_step, u_loss = self._rng.random(2)
        self.bad = bool(u_step >= p.p_bad_good) if self.bad else bool(u_step < p.p_good_bad)
        return bool(u_loss < (p.loss_bad if self.bad else p.loss_good))
