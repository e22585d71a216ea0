"""Parameter sweeps: many in-process runs of one scenario on Dask, one results table, plots.

`spec` checks a sweep file, `cells` expands it (cases x grid x seeds), `cell` runs one cell
exactly as `run_scenario.sh --mode inprocess` does, `engine` submits the cells to a Dask
cluster, `folder` and `table` write what they leave, `aggregate` and `figures` draw the
trade-off, heat maps and stability maps. `scripts/sweep.sh` is `cli`; README "Parameter
sweeps", docs/architecture.md.
"""
from __future__ import annotations

from .cell import CellResult, CellTask, run_cell
from .cells import Cell, expand
from .spec import Sweep, load_sweep

__all__ = ["Sweep", "Cell", "CellTask", "CellResult", "load_sweep", "expand", "run_cell"]
