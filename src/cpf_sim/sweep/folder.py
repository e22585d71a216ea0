"""A sweep folder: what `scripts/sweep.sh` leaves and `cpf sweep plot` reads.

    <out>/sweep.yaml          the sweep file as given
    <out>/sweep.json          the resolved sweep: scenario, swept columns, windows, plots
    <out>/cells/<id>/         cell.json (arguments, equivalent command, status, error, worker)
                              and, when the run got that far, summary.json and scenario.yaml
                              (with --figures: series.npz and the run's figures too)
    <out>/results.csv, results.parquet, fig_*.png

A cell is done when its summary.json exists (written last, atomically): `--resume` skips it.
"""
from __future__ import annotations

import json
import os
from pathlib import Path

from .cell import CellResult
from .cells import Cell
from .spec import Sweep

__all__ = ["SweepFolder", "FolderError"]


def _shown(path: Path) -> str:
    """A path as a command line run from here would name it."""
    rel = os.path.relpath(path)
    return str(path) if rel.startswith("..") else rel


class FolderError(ValueError):
    """The output folder cannot take this sweep (one line, exit status 2)."""


class SweepFolder:
    """The files of one sweep's output folder."""

    def __init__(self, root: Path):
        self.root = Path(root)
        self.cells = self.root / "cells"

    def prepare(self, sweep: Sweep, resume: bool) -> None:
        """Create the folder; refuse one that holds something else (a sweep never writes over
        another unless told to --resume it)."""
        busy = self.root.exists() and (not self.root.is_dir() or any(self.root.iterdir()))
        if busy and not resume:
            raise FolderError(f"sweep folder refused: {self.root} already exists and is not "
                              "empty: --resume to finish that sweep, or choose another --out")
        if busy and not (self.root / "sweep.json").is_file():
            raise FolderError(f"sweep folder refused: {self.root} is not a sweep folder "
                              "(no sweep.json): choose another --out")
        self.cells.mkdir(parents=True, exist_ok=True)
        (self.root / "sweep.yaml").write_bytes(Path(sweep.file).read_bytes())
        self._write_json(self.root / "sweep.json", {
            "name": sweep.name, "description": sweep.description, "file": sweep.file,
            "scenario": str(sweep.scenario), "columns": sweep.columns,
            "windows": list(sweep.windows), "stop_on_divergence": sweep.stop_on_divergence,
            "plots": sweep.plots})

    def done(self, cell: Cell) -> bool:
        return (self.cells / cell.id / "summary.json").is_file()

    def write(self, cell: Cell, result: CellResult, sweep: Sweep) -> None:
        """The cell's files and cell.json; summary.json last, so a half-written cell is not
        taken for a done one."""
        folder = self.cells / cell.id
        folder.mkdir(parents=True, exist_ok=True)
        self._write_json(folder / "cell.json", {
            "id": cell.id, "case": cell.case, "seed": cell.seed, "t_final": cell.t_final,
            "overrides": list(cell.overrides), "params": dict(cell.params),
            "command": cell.command(_shown(sweep.scenario), sweep.stop_on_divergence),
            "status": result.status,
            "error": result.error, "worker": result.worker, "wall": result.wall})
        files = dict(result.files)
        summary = files.pop("summary.json", None)
        for name, data in files.items():
            (folder / name).write_bytes(data)
        if summary is not None:
            tmp = folder / "summary.json.tmp"
            tmp.write_bytes(summary)
            os.replace(tmp, folder / "summary.json")
        else:
            (folder / "summary.json").unlink(missing_ok=True)

    def read(self, cell: Cell) -> tuple[dict, dict | None]:
        """(cell.json, summary.json or None) of a cell; a cell never run has status
        `missing`."""
        folder = self.cells / cell.id
        meta_file, summary_file = folder / "cell.json", folder / "summary.json"
        meta = (json.loads(meta_file.read_text()) if meta_file.is_file()
                else {"status": "missing", "error": "not run"})
        summary = json.loads(summary_file.read_text()) if summary_file.is_file() else None
        return meta, summary

    def config(self) -> dict:
        path = self.root / "sweep.json"
        if not path.is_file():
            raise FolderError(f"not a sweep folder: {self.root} (no sweep.json)")
        return json.loads(path.read_text())

    @staticmethod
    def _write_json(path: Path, data: dict) -> None:
        path.write_text(json.dumps(data, indent=2, allow_nan=False, default=str) + "\n")
