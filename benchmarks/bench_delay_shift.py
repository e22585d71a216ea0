"""How much a window's coordination error max moves when every link delay moves a little.

    python benchmarks/bench_delay_shift.py scenarios/paper_auv3_clocks.yaml
                                           [--shift S ...] [--seeds K] [--set KEY=VALUE ...]

In process, the scenario once per shift s (default 0, 1, 10, 25 and 50 ms): its uniform delay
model [low, high] becomes [low + s, high + s], so that each packet's draw (the same seeded
number) is s longer, and a few packets (1 ms) or all (50 ms, one step) are delivered a step
later. That is the order of what an async run changes against lockstep (a delay realized in
ROS time plus the relay's tick and the receiver's phase, not in whole steps), without any
async run. Run twice: `two_way` (the file) and `synchronized` (every clock true time,
compensation off), so that what moves without any clock offset shows apart. Prints a
markdown table: tx and each window's coordination error max per shift, and its change
against s = 0 (docs/measured-results.md, "Async runs"). `--seeds K` repeats it for seeds 1..K
(another draw of every delay), to set a shift's moves beside the spread over draws.
"""
from __future__ import annotations

import argparse

from cpf_sim.inprocess import run_inprocess
from cpf_sim.modes import RunMode
from cpf_sim.results.summary import summarize
from cpf_sim.scenario.definition import load_scenario

SHIFTS_MS = (0.0, 0.5, 1.0, 10.0, 25.0, 50.0)


def synchronized(scenario) -> list[str]:
    return [*(f"agents.{s.name}.clock={{offset: 0.0, drift_ppm: 0.0}}" for s in scenario.specs),
            "communication.clock_sync=none"]


def shifted(path: str, sets: list[str], shift: float) -> dict:
    """summary.json of the in-process run with every delay `shift` seconds longer."""
    delay = load_scenario(path, sets).data["links"]["delay"]
    if delay.get("model") != "uniform":
        raise SystemExit(f"{path}: links.delay.model = {delay.get('model')!r}: expected uniform")
    low, high = float(delay["low"]) + shift, float(delay["high"]) + shift
    scenario = load_scenario(path, [*sets, f"links.delay={{model: uniform, low: {low!r}, "
                                           f"high: {high!r}}}"])
    series, wall = run_inprocess(scenario)
    return summarize(series, scenario, mode=RunMode.INPROCESS, wall_s=wall)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("scenario")
    ap.add_argument("--shift", action="append", type=float, dest="shifts_ms",
                    help="milliseconds added to every delay (repeatable)")
    ap.add_argument("--set", action="append", default=[], dest="sets")
    ap.add_argument("--seeds", type=int, default=0,
                    help="also run seeds 1..K (default: the file's seed only)")
    args = ap.parse_args()
    base = load_scenario(args.scenario, args.sets)
    print("| run | seed | shift (ms) | tx | " + " | ".join(base.windows) + " |")
    print("|---" * (4 + len(base.windows)) + "|")
    seeds = range(1, args.seeds + 1) if args.seeds else (base.seed,)
    for name, sets in (("two_way", args.sets), ("synchronized", [*args.sets,
                                                                 *synchronized(base)])):
        for seed in seeds:
            _print_shifts(args, name, [*sets, f"seed={seed}"], base.windows)


def _print_shifts(args, name: str, sets: list[str], windows) -> None:
    reference = None
    for ms in args.shifts_ms or SHIFTS_MS:
        s = shifted(args.scenario, sets, ms / 1e3)
        reference = reference or s
        cells = []
        for w in windows:
            got, ref = s["windows"][w]["coord_error_max"], \
                reference["windows"][w]["coord_error_max"]
            cells.append(f"{got:.3f} ({100 * (got - ref) / ref:+.0f} %)")
        print(f"| {name} | {sets[-1].split('=')[1]} | {ms:g} | {s['tx_total']} | "
              + " | ".join(cells) + " |", flush=True)


if __name__ == "__main__":
    main()
