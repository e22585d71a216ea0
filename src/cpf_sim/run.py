"""`scripts/run_scenario.sh`: run a scenario and leave a run folder (SPEC section 6).

    run_scenario.sh [SCENARIO.yaml] [--mode inprocess|distributed] [--out DIR] [--seed N]
                    [--t-final S] [--set key=value]...

The scenario is loaded and validated before anything starts; a bad one is refused with an
error naming the file, the key, the value and what was expected (exit status 2).
"""
from __future__ import annotations

import argparse
import datetime as _dt
import sys
import time
from pathlib import Path

import yaml

from cpf_coordination.config import ConfigError

from .argtypes import positive_float
from .rundir import write_run_folder
from .scenario import DEFAULT_SCENARIO, Scenario, load_scenario


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="run_scenario.sh", description=__doc__.split("\n\n")[0])
    p.add_argument("scenario", nargs="?", default=str(DEFAULT_SCENARIO),
                   help=f"scenario YAML (default: {DEFAULT_SCENARIO.name})")
    p.add_argument("--mode", choices=("inprocess", "distributed"), default="distributed")
    p.add_argument("--out", type=Path, help="run folder (default runs/<scenario>-<UTC time>/)")
    p.add_argument("--seed", type=int)
    p.add_argument("--t-final", type=float, dest="t_final")
    p.add_argument("--clock", choices=("lockstep", "realtime"), default="lockstep",
                   help="distributed mode: as fast as possible, or paced to wall time x --rate")
    p.add_argument("--rate", type=positive_float, default=1.0,
                   help="real-time factor of --clock realtime (> 0)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", dest="overrides",
                   help="override a scenario value by its dotted path (repeatable)")
    p.add_argument("--stop-on-divergence", action="store_true",
                   help="end the run at the first divergent step (exit status 3)")
    return p.parse_args(argv)


class ProgressLine:
    """One self-overwriting line: sim time, real-time factor, transmissions."""

    def __init__(self, scenario: Scenario, stream=sys.stderr, period: float = 0.5):
        self.scenario, self.stream, self.period = scenario, stream, period
        self.last = -1.0
        self.diverged = False

    def __call__(self, step: int, wall: float, tx: int, diverged_at: float | None = None
                 ) -> None:
        final = step == self.scenario.n_steps - 1
        news = diverged_at is not None and not self.diverged
        if not final and not news and wall - self.last < self.period:
            return
        self.last = wall
        self.diverged = diverged_at is not None
        t = step * self.scenario.dt
        rtf = t / wall if wall > 0 else float("inf")
        flag = f"   DIVERGED at t = {diverged_at:g} s" if self.diverged else ""
        self.stream.write(f"\r[cpf] t = {t:8.2f} / {self.scenario.t_final:g} s   "
                          f"rtf {rtf:7.1f}   tx {tx:6d}{flag}")
        if final:
            self.stream.write("\n")
        self.stream.flush()


def default_out(scenario: Scenario) -> Path:
    stamp = _dt.datetime.now(_dt.timezone.utc).strftime("%Y%m%dT%H%M%SZ")
    return Path("runs") / f"{scenario.name}-{stamp}"


def main(argv=None) -> int:
    args = parse_args(argv)
    try:
        scenario = load_scenario(args.scenario, args.overrides, seed=args.seed,
                                 t_final=args.t_final)
    except ConfigError as exc:
        print(f"[cpf] scenario refused: {exc}", file=sys.stderr)
        return 2
    out = args.out or default_out(scenario)
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        print(f"[cpf] run folder refused: {out} already exists and is not an empty folder "
              "(a run never overwrites another): choose another --out or remove it",
              file=sys.stderr)
        return 2
    out.mkdir(parents=True, exist_ok=True)
    (out / "scenario.yaml").write_text(yaml.safe_dump(scenario.data, sort_keys=False))
    print(f"[cpf] {scenario.name}: {len(scenario.specs)} agents, {scenario.n_steps} steps, "
          f"mode {args.mode}, seed {scenario.seed} -> {out}", file=sys.stderr)
    started = time.perf_counter()
    if args.mode == "inprocess":
        from .runner import run_inprocess
        series, wall = run_inprocess(scenario, ProgressLine(scenario),
                                     stop_on_divergence=args.stop_on_divergence)
        summary = write_run_folder(out, scenario, series, args.mode, wall)
    else:
        from .distributed import RunFailed, run_distributed
        from .recording.rebuild import analyze_recording
        try:
            recording = run_distributed(scenario, out, ProgressLine(scenario), mode=args.clock,
                                        rate=args.rate,
                                        stop_on_divergence=args.stop_on_divergence)
        except RunFailed as exc:
            print(f"\n[cpf] run failed: {exc}", file=sys.stderr)
            return 1
        except KeyboardInterrupt:
            # every node got the SIGINT too and run_distributed has stopped them; the
            # recorder finished its file
            print(f"\n[cpf] interrupted; every node stopped. The recording so far is in "
                  f"{out / 'recording'} (scripts/cpf bag info {out / 'recording'})",
                  file=sys.stderr)
            return 130
        # the summary and figures come from the recording, exactly as `cpf bag plot` does
        summary = analyze_recording(recording, out)
    if summary["steps"] < scenario.n_steps:
        print(file=sys.stderr)                   # the progress line stopped short of the end
    return report_end(summary, out, time.perf_counter() - started, args.stop_on_divergence)


def report_end(summary: dict, out: Path, wall: float, stop_on_divergence: bool) -> int:
    """The last line of a run, and its exit status (3: stopped at a divergence)."""
    diverged = (f"; DIVERGED at t = {summary['diverged_at']:g} s "
                f"({summary['divergence_cause']})" if summary["diverged"] else "")
    print(f"[cpf] done in {wall:.1f} s: tx {summary['tx_total']}, "
          f"estimate bound violations {summary['estimate_bound_violations']}, "
          f"neighbour bound violations {summary['neighbour_bound_violations']}{diverged}; "
          f"run folder {out}", file=sys.stderr)
    return 3 if summary["diverged"] and stop_on_divergence else 0


if __name__ == "__main__":
    sys.exit(main())
