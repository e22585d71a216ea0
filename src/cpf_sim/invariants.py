"""The estimation-error invariants of a run, checked on the recorded series.

Own estimators: `estimate_error <= estimate_bound` (eq. (10), or eq. (21) with delays).
Neighbours' copies: what j holds of i, against the bound i reports for that copy; a copy that
missed a packet (lost, or its echo lost) is outside eq. (21)'s assumptions and is counted
apart. Definitions: docs/coordination.md, "What the neighbours hold".
"""
from __future__ import annotations

import numpy as np

from cpf_sim.series import RunSeries

__all__ = ["BOUND_TOLERANCE", "bound_violations", "neighbour_errors", "neighbour_violations"]

BOUND_TOLERANCE = 1e-9      # an error may exceed its bound by this (rounding)


def bound_violations(series: RunSeries) -> np.ndarray:
    """(K, n) bool: estimate_error > estimate_bound + 1e-9 (NaN compares false)."""
    err = np.asarray(series.data["estimate_error"], dtype=float)
    bound = np.asarray(series.data["estimate_bound"], dtype=float)
    with np.errstate(invalid="ignore"):
        return err > bound + BOUND_TOLERANCE


def neighbour_errors(series: RunSeries) -> np.ndarray:
    """(K, P) |gamma_hat - gamma_subject| of the copy each holder holds of each subject
    (`series.pairs` gives (holder, subject) per column)."""
    subject = series.pairs[:, 1]
    return np.abs(series.data["held"] - series.data["gamma"][:, subject])


def neighbour_violations(series: RunSeries) -> tuple[np.ndarray, np.ndarray]:
    """(K, P) bool twice: copies over their bound that hold the packet the protocol says they
    should (`synchronized`), and those that missed one (`after_loss`)."""
    err = neighbour_errors(series)
    with np.errstate(invalid="ignore"):
        over = err > series.data["link_bound"] + BOUND_TOLERANCE
    synchronized = series.data["held_sequence"] == series.data["link_sequence"]
    return over & synchronized, over & ~synchronized
