"""Seeds aggregated: the statistics the sweep figures draw, and the Pareto front.

A *point* of a sweep is a setting (case and swept values) over all its seeds; its value is
the mean over the seeds that measured it, its spread the min, max and standard deviation.
Pure pandas, no matplotlib: the figures module draws what this computes.
"""
from __future__ import annotations

import numpy as np
import pandas as pd

__all__ = ["aggregate", "pareto_front", "measured", "ordered_values"]


def measured(df: pd.DataFrame, *columns: str) -> pd.DataFrame:
    """The rows where every one of `columns` has a value (a failed cell has none)."""
    keep = np.ones(len(df), dtype=bool)
    for c in columns:
        keep &= df[c].notna().to_numpy()
    return df[keep]


def aggregate(df: pd.DataFrame, by: list[str], values: list[str]) -> pd.DataFrame:
    """One row per distinct `by`; per value: `<v>` (mean over seeds), `<v>.min`, `<v>.max`,
    `<v>.std` (0 for one seed) and `n` (how many rows)."""
    rows = []
    for key, group in df.groupby(by, dropna=False, sort=False):
        key = key if isinstance(key, tuple) else (key,)
        row = dict(zip(by, key, strict=True))
        row["n"] = len(group)
        for v in values:
            x = pd.to_numeric(group[v], errors="coerce").astype(float).to_numpy()
            x = x[np.isfinite(x)]
            stats = (x.mean(), x.min(), x.max(), x.std()) if x.size else (np.nan,) * 4
            row.update({v: stats[0], f"{v}.min": stats[1], f"{v}.max": stats[2],
                        f"{v}.std": stats[3]})
        rows.append(row)
    return pd.DataFrame(rows, columns=[*by, "n"] + [f"{v}{s}" for v in values
                                                     for s in ("", ".min", ".max", ".std")])


def pareto_front(x, y, rtol: float = 1e-6) -> np.ndarray:
    """Indices of the points not dominated when both x and y are to be small, sorted by x
    (a point is dominated when another is no worse in both and better in one). y values
    within `rtol` of each other count as equal: two runs with the same error peak up to
    rounding are not told apart by their last digits."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    ok = np.flatnonzero(np.isfinite(x) & np.isfinite(y))
    order = ok[np.lexsort((y[ok], x[ok]))]
    front, best = [], np.inf
    for i in order:
        if not front or y[i] < best - rtol * abs(best):
            front.append(i)
            best = y[i]
    return np.array(front, dtype=int)


def ordered_values(series: pd.Series) -> list:
    """The distinct values of a column: numbers sorted, anything else in order of
    appearance; no missing value."""
    values = list(dict.fromkeys(v for v in series.tolist() if not pd.isna(v)))
    if values and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
        return sorted(values)
    return values
