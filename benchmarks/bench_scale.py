"""Benchmark: distributed runs of fleets of N AUVs, K vehicles per process, against the bare
barrier with as many processes and against the in-process run.

    .venv/bin/python benchmarks/bench_scale.py [--n 3 10 32 64] [--k 1 8 auto] [--hosts local]
                                               [--t-final S] [--graph ring] [--seed S]
                                               [--before REV] [--repeat R]

Each fleet is `cpf scenario fleet --n N --graph G --seed S` (cpf_sim.scenario.fleet_generator).
K `auto` is the default layout (`--vehicles-per-process auto`: one vehicle process per core
this process may use), printed as the K it chose. For every N, K and hosts it prints one
markdown row:
- ms/step, RTF: the clock's stepping wall time (as summary.json's wall_s);
- start-up s: from the command's `main` (in a fresh interpreter, its module imported) to the
  clock's Step 0 (every node ready);
- end s: from the last step to the launcher's return (nodes drained, recording closed);
  analysis s: reading the recording and writing the run folder (summary, series, figures);
  end + analysis is the time from the last step to the run folder;
- RSS MiB: the largest sum over the run's node processes of their resident memory;
- CPU s: the CPU time (user + system) of the run's node processes, start-up to end, as last
  sampled (every 0.5 s) before each exited;
- vs barrier: ms/step over the bare barrier's (the clock and one do-nothing participant per
  vehicle process plus the relay, bench_distributed.bare_barrier); vs in-process likewise.
With --before REV each run is followed by the same run on the library of commit REV (a git
worktree, benchmarks/before.py; the command and its nodes import it), printed as a row of
hosts "local at REV", then the two ratios (ms/step and CPU, today over REV) and, at the end,
their medians; the in-process and bare-barrier references are today's. --repeat R takes R
runs (R pairs) of each layout.
A run that fails is named, and its run folder is kept (moved out of the temporary folder,
which goes at the end) and its path printed: the nodes' logs in logs/, the command's stderr in
command.log. This is a benchmark, not a test: it asserts nothing.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import yaml

from before import library_env, worktree  # benchmarks/ is no package: run as a script there

COLUMNS = ("N", "K", "hosts", "processes", "ms/step", "RTF", "vs barrier", "vs in-process",
           "start-up s", "end s", "analysis s", "RSS MiB", "CPU s")


class RssSampler:
    """The largest total resident memory of the processes whose command line names `marker`
    (every node of a run names its run folder), sampled every `period` s in a thread."""

    def __init__(self, marker: str, period: float = 0.5):
        self.marker, self.period, self.peak = marker.encode(), period, 0
        self.cpu: dict[str, float] = {}           # pid: its CPU seconds when last seen
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join()

    def _run(self):
        while not self._stop.wait(self.period):
            self.peak = max(self.peak, self.total())

    def total(self) -> int:
        total = 0
        for pid in filter(str.isdigit, os.listdir("/proc")):
            if int(pid) == os.getpid():
                continue
            try:
                cmdline = Path(f"/proc/{pid}/cmdline").read_bytes()
                if self.marker not in cmdline or b"--one" in cmdline:    # not the runner
                    continue
                for line in Path(f"/proc/{pid}/status").read_text().splitlines():
                    if line.startswith("VmRSS:"):
                        total += int(line.split()[1]) * 1024
                ticks = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[11:13]
                self.cpu[pid] = sum(map(int, ticks)) / os.sysconf("SC_CLK_TCK")
            except OSError:            # gone meanwhile
                pass
        return total


def one_run(argv: list[str]) -> dict:
    """In a fresh interpreter (as `run_scenario.sh` is): the command's own `main`, timed by
    phase through its progress line and its analysis call."""
    import cpf_sim.launch.run_scenario as command
    import cpf_sim.recording.rebuild as rebuild  # what the distributed mode imports first

    marks = {}
    show, analyze = command.ProgressLine.__call__, rebuild.analyze_recording

    def progress(self, step, wall, *rest):
        marks.setdefault("first", time.perf_counter())
        marks["last"], marks["wall"] = time.perf_counter(), wall
        return show(self, step, wall, *rest)

    def analysis(*args, **kwargs):
        marks["returned"] = time.perf_counter()
        summary = analyze(*args, **kwargs)
        marks["written"] = time.perf_counter()
        return summary

    command.ProgressLine.__call__, rebuild.analyze_recording = progress, analysis
    launched = time.perf_counter()
    if command.main(argv) != 0:
        raise SystemExit("the run failed")
    return {"wall": marks["wall"], "startup": marks["first"] - launched,
            "end": marks["returned"] - marks["last"],
            "analysis": marks["written"] - marks["returned"]}


def distributed(file: Path, t_final: float, workdir: Path, k: str, hosts: str,
                library: Path | None = None) -> dict | None:
    """One recorded distributed run of the real command, in a subprocess, on this library or
    on the one in `library` (a commit's src/: the command and every node it starts import it);
    None if it failed (its error is printed)."""
    out = workdir / f"run-k{k}-{hosts}" if library is None else \
        workdir / f"run-k{k}-{hosts}-{library.parent.name}"
    argv = [str(file), "--t-final", str(t_final), "--vehicles-per-process", k,
            "--out", str(out)] + (["--hosts", hosts] if hosts != "local" else [])
    with RssSampler(str(out)) as rss:
        r = subprocess.run([sys.executable, __file__, "--one", json.dumps(argv)],
                           capture_output=True, text=True, env=library_env(library))
    if r.returncode != 0:
        why = [line for line in r.stderr.splitlines() if "failed" in line or "refused" in line]
        kept = keep_failed(out, r.stderr)
        print(f"  the run {' '.join(argv)} failed: {' '.join(why[-2:])}\n"
              f"  its run folder (the nodes' logs in logs/, the command's in command.log) is "
              f"kept: {kept}", flush=True)
        return None
    shutil.rmtree(out)                  # the figures are all it keeps (and --repeat reuses it)
    return {**json.loads(r.stdout.strip().splitlines()[-1]), "rss": rss.peak,
            "cpu": sum(rss.cpu.values())}


def warm(library: Path, file: Path) -> None:
    """A short in-process run on the older library, so that its compiled closed loop is in
    numba's on-disk cache before its first timed run (a fresh worktree has none)."""
    code = ("import sys; from cpf_sim.inprocess import run_inprocess; from cpf_sim.scenario."
            "definition import load_scenario; run_inprocess(load_scenario(sys.argv[1], "
            "t_final=1.0))")
    subprocess.run([sys.executable, "-c", code, str(file)], env=library_env(library),
                   check=True, capture_output=True)


def keep_failed(out: Path, stderr: str) -> Path:
    """A failed run's folder moved out of the benchmark's temporary folder (which goes at the
    end) to a folder of its own that stays, with the command's stderr beside the nodes' logs."""
    kept = Path(tempfile.mkdtemp(prefix=f"bench_scale-failed-{out.parent.name}-{out.name}-"))
    if out.exists():
        shutil.move(str(out), kept / out.name)
    (kept / "command.log").write_text(stderr)
    return kept / out.name if (kept / out.name).exists() else kept


def row(scenario, layout: tuple[str, int], hosts, run, barrier, inproc) -> list[str]:
    """One table row: N vehicles at k per process (`layout`: as asked, and k), the run's
    figures against the bare barrier's and the in-process run's wall times."""
    (asked, k), n = layout, len(scenario.specs)
    steps, t_final = scenario.n_steps, scenario.t_final
    procs = math.ceil(n / k)
    ms = run["wall"] / steps * 1e3
    return [str(n), f"auto ({k})" if asked == "auto" else str(k), hosts, str(procs),
            f"{ms:.2f}", f"{t_final / run['wall']:.1f}",
            f"{ms / (barrier / steps * 1e3):.1f}×", f"{ms / (inproc / steps * 1e3):.1f}×",
            f"{run['startup']:.1f}", f"{run['end']:.1f}", f"{run['analysis']:.1f}",
            f"{run['rss'] / 2**20:.0f}", f"{run['cpu']:.1f}"]


def main():
    if len(sys.argv) == 3 and sys.argv[1] == "--one":
        print(json.dumps(one_run(json.loads(sys.argv[2]))))
        return
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, nargs="+", default=[3, 10, 32, 64])
    ap.add_argument("--k", nargs="+", default=["1", "8", "auto"])
    ap.add_argument("--hosts", nargs="+", default=["local"], choices=("local", "netns"))
    ap.add_argument("--t-final", type=float, default=20.0)
    ap.add_argument("--graph", default="ring")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--before", metavar="REV",
                    help="each run also on the library of commit REV, right after it")
    ap.add_argument("--repeat", type=int, default=1, metavar="R",
                    help="R runs of each layout (with --before: R alternating pairs)")
    args = ap.parse_args()
    from bench_distributed import bare_barrier
    from cpf_sim.inprocess import run_inprocess
    from cpf_sim.launch.options import RunOptions
    from cpf_sim.scenario.definition import load_scenario
    from cpf_sim.scenario.fleet_generator import fleet_scenario

    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, Python "
          f"{platform.python_version()}; load average before: {os.getloadavg()[0]:.2f}; "
          f"fleets: {args.graph} graph, seed {args.seed}, t_final {args.t_final:g} s")
    print("| " + " | ".join(COLUMNS) + " |\n|" + "---|" * len(COLUMNS), flush=True)
    library = worktree(args.before) / "src" if args.before else None
    ratios: list[tuple[float, float]] = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in args.n:
            work = Path(tmp) / f"n{n}"
            work.mkdir()
            file = work / "fleet.yaml"
            file.write_text(yaml.safe_dump(fleet_scenario(n, args.graph, args.seed),
                                           sort_keys=False))
            scenario = load_scenario(file, t_final=args.t_final)
            _, inproc = run_inprocess(scenario)
            if library is not None:
                warm(library, file)
            barriers = {}
            for asked in args.k:
                k = RunOptions(vehicles_per_process=None if asked == "auto" else int(asked),
                               hosts=args.hosts[0]).per_process(n)
                procs = math.ceil(n / k)
                if procs not in barriers:          # vehicle processes + the relay
                    barriers[procs] = bare_barrier(
                        scenario, [f"participant{i}" for i in range(procs + 1)], work)
                for h in args.hosts:
                    for _ in range(args.repeat):
                        runs = [(h, distributed(file, args.t_final, work, asked, h))]
                        if library is not None:
                            # the same layout, by number (an older command may not know auto)
                            runs.append((f"{h} at {args.before}", distributed(
                                file, args.t_final, work, str(k), h, library)))
                        report(runs, (scenario, (asked, k), barriers[procs], inproc), ratios)
            print(f"  N = {n}: in-process {inproc / scenario.n_steps * 1e3:.2f} ms/step; "
                  "bare barrier " + ", ".join(
                      f"{p + 1} participants {w / scenario.n_steps * 1e3:.2f} ms/step"
                      for p, w in barriers.items()), flush=True)
    if ratios:
        print(f"against {args.before}, median of {len(ratios)} pairs: ms/step "
              f"{statistics.median(r[0] for r in ratios):.2f}×, CPU "
              f"{statistics.median(r[1] for r in ratios):.2f}×")


def report(runs: list[tuple[str, dict | None]], reference: tuple, ratios: list) -> None:
    """The rows of a run (and of the same run on the older library: then its ratios, kept
    in `ratios`); `reference`: (scenario, layout, barrier, in-process) as `row` takes them."""
    scenario, layout, barrier, inproc = reference
    for label, run in runs:
        if run is not None:
            print("| " + " | ".join(row(scenario, layout, label, run, barrier, inproc)) + " |",
                  flush=True)
    if len(runs) == 2 and runs[0][1] is not None and runs[1][1] is not None:
        ratios.append(ratio(runs[0][1], runs[1][1]))
        print(f"  against {runs[1][0].split(' at ')[1]}: ms/step {ratios[-1][0]:.2f}×, "
              f"CPU {ratios[-1][1]:.2f}×", flush=True)


def ratio(after: dict, before: dict) -> tuple[float, float]:
    """(stepping wall, node CPU) of a run over those of the same run on the older library."""
    return after["wall"] / before["wall"], after["cpu"] / before["cpu"]


if __name__ == "__main__":
    main()
