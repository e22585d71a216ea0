"""Sweep scaling: the cells of a sweep run serially in one process, then on a local Dask
cluster of N workers (scripts/sweep.sh's engine), with the ratio of the wall times.

    .venv/bin/python benchmarks/bench_sweep.py [SWEEP.yaml] [--workers N] [--cells K]
                                               [--repeat N]

Default: sweeps/policies_paper.yaml (56 cells of the paper's 400 s run), 2 workers. The
Dask figure includes starting the cluster and the workers' imports; the serial one is a
loop over `run_cell` in this process (modules already imported), which is the fairest
serial baseline. Prints the machine and its load average, since the machine may be shared.
"""
from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

from cpf_sim.sweep.cell import CellTask, run_cell
from cpf_sim.sweep.cells import expand
from cpf_sim.sweep.engine import dask_client, run_cells
from cpf_sim.sweep.folder import SweepFolder
from cpf_sim.sweep.spec import load_sweep

ROOT = Path(__file__).resolve().parents[1]


def machine() -> str:
    model = next((line.split(":", 1)[1].strip() for line in
                  Path("/proc/cpuinfo").read_text().splitlines()
                  if line.startswith("model name")), platform.processor())
    return (f"{platform.machine()}, {os.cpu_count()} cores ({model}), Python "
            f"{platform.python_version()}, load average {os.getloadavg()[0]:.2f}")


def serial(sweep, cells) -> float:
    started = time.perf_counter()
    for cell in cells:
        result = run_cell(CellTask(cell, str(sweep.scenario), sweep.stop_on_divergence))
        assert result.summary is not None, result.error
    return time.perf_counter() - started


def on_dask(sweep, cells, workers: int) -> tuple[float, float]:
    """(wall with the cluster's start, wall of the cells alone)."""
    started = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        folder = SweepFolder(Path(tmp) / "out")
        folder.prepare(sweep, resume=False)
        with dask_client(workers) as client, open(os.devnull, "w") as quiet:
            outcome = run_cells(sweep, cells, folder, client, stream=quiet)
    return time.perf_counter() - started, outcome.wall


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("sweep", nargs="?", default=str(ROOT / "sweeps" / "policies_paper.yaml"))
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--cells", type=int, help="only the first K cells")
    p.add_argument("--repeat", type=int, default=1,
                   help="alternate the two N times; the ratio is of the fastest of each "
                        "(the least disturbed by other work on a shared machine)")
    args = p.parse_args(argv)
    sweep = load_sweep(args.sweep)
    cells = expand(sweep)[: args.cells]
    print(f"machine: {machine()}")
    print(f"sweep:   {sweep.name}, {len(cells)} cells")
    dask_walls, serial_walls = [], []
    for _ in range(args.repeat):
        dask_all, dask_cells = on_dask(sweep, cells, args.workers)
        dask_walls.append(dask_all)
        print(f"dask, {args.workers} workers        wall {dask_all:8.1f} s  (cells alone "
              f"{dask_cells:.1f} s; load average now {os.getloadavg()[0]:.2f})", flush=True)
        serial_walls.append(serial(sweep, cells))
        print(f"serial, one process      wall {serial_walls[-1]:8.1f} s  (load average now "
              f"{os.getloadavg()[0]:.2f})", flush=True)
    print(f"ratio dask / serial      {min(dask_walls) / min(serial_walls):8.2f}   (fastest of "
          f"{args.repeat} each: {min(dask_walls):.1f} s / {min(serial_walls):.1f} s; ideal "
          f"{1 / args.workers:.2f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
