"""The results table of a sweep: one row per cell, `<out>/results.csv` and `results.parquet`.

Columns: `cell`, `case`, `seed`, `status` (ok | failed | missing), `error`; one per swept
key, named by the dotted key (or the derived axis); `trigger_policy`, `tx_total`,
`diverged`, `diverged_at`, `neighbour_estimate_error_max`, `estimate_bound_violations`,
`wall_s`; per window `<window>.tx`, `.coord_error_max`, `.coord_error_mean`,
`.pf_error_max`. Values come from each cell's summary.json (docs/results.md).
"""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pandas as pd

from .cells import Cell
from .folder import SweepFolder
from .plotspec import TOP_METRICS, WINDOW_METRICS
from .spec import Sweep

__all__ = ["results_table", "write_table", "read_table", "CSV", "PARQUET"]

CSV, PARQUET = "results.csv", "results.parquet"


def _row(sweep: Sweep, cell: Cell, meta: dict, summary: dict | None) -> dict:
    s = summary or {}
    seed = s.get("seed", cell.seed if cell.seed is not None else sweep.scenario_seed)
    row: dict[str, Any] = {"cell": cell.id, "case": cell.case, "seed": seed,
                           "status": meta.get("status", "missing"),
                           "error": meta.get("error", "")}
    row.update(dict(cell.params))
    row["trigger_policy"] = s.get("trigger_policy")
    row.update({k: s.get(k) for k in TOP_METRICS})
    for w, stats in s.get("windows", {}).items():
        row.update({f"{w}.{m}": stats.get(m) for m in WINDOW_METRICS})
    return row


def _column(values: list) -> list:
    """One type per column, as parquet wants: lists and mappings as JSON text; numbers and
    text mixed as text; None where a cell has no value."""
    present = [v for v in values if v is not None and not (isinstance(v, float)
                                                           and math.isnan(v))]
    if any(isinstance(v, (list, dict)) for v in present):
        return [None if v is None else json.dumps(v) for v in values]
    kinds = {bool if isinstance(v, bool) else (float if isinstance(v, (int, float)) else str)
             for v in present}
    if len(kinds) > 1:
        return [None if v is None else str(v) for v in values]
    return values


def results_table(sweep: Sweep, cells: list[Cell], folder: SweepFolder) -> pd.DataFrame:
    """One row per cell of the sweep, in cell order (cells not run yet: status missing)."""
    rows = [_row(sweep, c, *folder.read(c)) for c in cells]
    windows = list(sweep.windows)
    for r in rows:
        windows += [k.rsplit(".", 1)[0] for k in r if k.endswith(".tx")
                    and k.rsplit(".", 1)[0] not in windows and k not in sweep.columns]
    columns = (["cell", "case", "seed", "status", "error"] + sweep.columns
               + ["trigger_policy", *TOP_METRICS]
               + [f"{w}.{m}" for w in windows for m in WINDOW_METRICS])
    data = {c: _column([r.get(c) for r in rows]) for c in columns}
    df = pd.DataFrame(data, columns=columns)
    for c in columns:                  # nullable types: a failed cell leaves a gap, not NaN
        present = [v for v in data[c] if v is not None]
        if present and all(isinstance(v, bool) for v in present):
            df[c] = df[c].astype("boolean")
        elif present and all(isinstance(v, int) and not isinstance(v, bool) for v in present):
            df[c] = df[c].astype("Int64")
    return df


def write_table(df: pd.DataFrame, out: Path) -> tuple[Path, Path]:
    csv, parquet = Path(out) / CSV, Path(out) / PARQUET
    df.to_csv(csv, index=False)
    df.to_parquet(parquet, index=False)
    return csv, parquet


def read_table(out: Path) -> pd.DataFrame:
    return pd.read_parquet(Path(out) / PARQUET)
