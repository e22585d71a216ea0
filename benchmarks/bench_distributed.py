"""Benchmark: the paper scenario in-process, distributed (lockstep), and a bare barrier.

    .venv/bin/python benchmarks/bench_distributed.py [SCENARIO] [--t-final S] [--hosts netns]
                                                     [--repeat N] [--before REV]
                                                     [--inprocess-only]

Prints wall time, per-step cost and real-time factor of each; the bare barrier is the clock
node with as many do-nothing participants as the distributed run has (vehicles + relay; named
participant0, ... so that none is held to the relay's ack rule),
stepping the same number of steps. With `--hosts netns` every process but the clock's group
runs on a network namespace of its own and all traffic is UDP over a bridge (cpf_sim.launch.hosts),
for the barrier too. The in-process figures are the best of --repeat runs (the wall, and the
process's CPU time over the run, less disturbed by other work); with --before REV the
same measurements run on the library of commit REV too (a git worktree,
benchmarks/before.py; its node processes too), alternating with this one, round by round: the
distributed figures are the best of --repeat rounds, and the recorded / bare ratio is printed
for each library. This is a benchmark, not a test: it asserts
nothing.
"""
import argparse
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

try:
    from cpf_sim.inprocess import run_inprocess
    from cpf_sim.keys.key_file import RunKeys, write_keys
    from cpf_sim.launch.domain import allocate_domain
    from cpf_sim.launch.hosts import BASE, make_hosts
    from cpf_sim.launch.launcher import RunFiles, run_distributed
    from cpf_sim.launch.options import RunOptions
    from cpf_sim.launch.processes import Launch
    from cpf_sim.launch.run_scenario import main as run_main
    from cpf_sim.ros import clock_lines
    from cpf_sim.scenario.definition import DEFAULT_SCENARIO, load_scenario
except ModuleNotFoundError:
    # a library from before cpf_sim's subpackages (9094696), as --before measures it: its
    # in-process runner is all the child needs (--emit-json)
    from cpf_sim.runner import run_inprocess
    from cpf_sim.scenario import DEFAULT_SCENARIO, load_scenario

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from before import EMIT, emit, measured  # noqa: E402  (benchmarks/ is no package)


def inprocess_figures(scenario) -> dict:
    """The in-process run's wall time, and the CPU time of this process over it (less
    disturbed than the wall by other work on a shared machine)."""
    cpu = time.process_time()
    wall = run_inprocess(scenario)[1]
    return {"in-process": wall, "cpu": time.process_time() - cpu}


def bare_barrier(scenario, participants: list[str], workdir: Path, hosts: str = "local"
                 ) -> float:
    """The clock stepping do-nothing participants (signed acks, as the run's nodes)."""
    return clock_run(scenario, workdir, hosts, {
        name: [str(HERE / "barrier_participant.py"), name] for name in participants},
        ["-p", "participants:=[" + ",".join(participants) + "]"])


def clock_run(scenario, workdir: Path, hosts: str, processes: dict[str, list[str]],
              clock_params: list[str], clock_script: list[str] = ()) -> float:
    """The clock (unrecorded) stepping `processes` (name: script and arguments, to which the
    keys file and the scenario file are appended); the clock's stepping wall time.
    `clock_script`: the clock's process is that script (and arguments), not the clock's."""
    scenario_file = workdir / "scenario.yaml"
    scenario_file.write_text(yaml.safe_dump(scenario.data, sort_keys=False))
    keys = RunKeys(scenario.names)
    keys_file = write_keys(workdir / "keys.json", keys.keys)     # the stand-ins read it too
    lease = allocate_domain()
    places = make_hosts(hosts, list(processes), workdir / "hosts", processes=len(processes))
    launch = Launch(workdir, lease.env(), hosts=places.__enter__())
    try:
        for name, args in processes.items():
            launch.start(name, [*args, str(keys_file), str(scenario_file)])
        files = RunFiles(scenario_file, workdir, keys)
        fd = keys.fd()
        clock_args = files.args("cpf_sim.ros.clock", "-p", "recorder:=false", *clock_params,
                                keys_fd=fd)
        if clock_script:
            clock_args = [*clock_script, str(keys_file), str(scenario_file), *clock_args[2:]]
        clock = launch.start("clock", clock_args, stdout=subprocess.PIPE, fds=(fd,))
        wall = None
        for text in clock.popen.stdout:
            line = clock_lines.parse(text)
            if isinstance(line, clock_lines.Progress):
                wall = line.wall_s
        if clock.popen.wait() != 0:
            raise RuntimeError(clock.tail())
        return wall
    finally:
        launch.stop()
        places.__exit__(None, None, None)
        lease.release()
        keys.remove()
        keys_file.unlink(missing_ok=True)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("scenario", nargs="?", default=str(DEFAULT_SCENARIO))
    ap.add_argument("--t-final", type=float)
    ap.add_argument("--hosts", choices=("local", "netns"), default="local")
    ap.add_argument("--repeat", type=int, default=1, help="in-process: the best of N runs")
    ap.add_argument("--before", metavar="REV", help="in-process: also the library of commit REV")
    ap.add_argument("--inprocess-only", action="store_true", help="no distributed runs")
    ap.add_argument(EMIT, action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    scenario = load_scenario(args.scenario, t_final=args.t_final)
    steps, t_final = scenario.n_steps, scenario.t_final
    if args.emit_json:
        emit({**inprocess_figures(scenario),
              **({} if args.inprocess_only else distributed_figures(scenario, args))})
        return
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, Python "
          f"{platform.python_version()}; scenario {scenario.name}: {steps} steps, "
          f"{len(scenario.names)} vehicles; hosts {args.hosts}"
          + (f" ({BASE} + one per participant, UDP over a bridge)" if args.hosts != "local"
             else " (one host, shared memory)"))

    def report(label, wall):
        print(f"{label:44s} wall {wall:8.2f} s   {wall / steps * 1e3:7.3f} ms/step   "
              f"rtf {t_final / wall:7.1f}")

    child = [args.scenario] + (["--t-final", str(args.t_final)] if args.t_final else [])
    after, before = [], []
    for _ in range(args.repeat):
        after.append(inprocess_figures(scenario))
        if args.before:
            before.append(measured(args.before, __file__, [*child, "--inprocess-only"]))
    best = {k: min(r[k] for r in after) for k in after[0]}
    report(f"in-process (best of {args.repeat})", best["in-process"])
    print(f"  its CPU time {best['cpu'] / steps * 1e3:.3f} ms/step")
    if before:
        old = {k: min(r[k] for r in before) for k in before[0]}
        report(f"in-process at {args.before} (best of {args.repeat})", old["in-process"])
        print(f"  its CPU time {old['cpu'] / steps * 1e3:.3f} ms/step")
        print(f"  speed-up {old['in-process'] / best['in-process']:.1f}x (wall), "
              f"{old['cpu'] / best['cpu']:.1f}x (CPU); load average now "
              f"{os.getloadavg()[0]:.2f}")
    if not args.inprocess_only:
        distributed_rounds(scenario, args, child, report)


def distributed_rounds(scenario, args, child: list[str], report) -> None:
    """--repeat rounds of the distributed figures (and, with --before, the same on the older
    library right after each), the best of each, and recorded / bare for each library."""
    libraries = {"": []} | ({f" at {args.before}": []} if args.before else {})
    for _ in range(args.repeat):
        libraries[""].append(distributed_figures(scenario, args))
        if args.before:
            libraries[f" at {args.before}"].append(measured(
                args.before, __file__, [*child, "--hosts", args.hosts]))
    for which, rounds in libraries.items():
        best = {k: min(r[k] for r in rounds) for k in DISTRIBUTED}
        for label in DISTRIBUTED:
            report(f"{label}{which} (best of {len(rounds)})", best[label])
        bare = best[DISTRIBUTED[0]]
        print(f"  recorded / bare barrier{which}: {best[DISTRIBUTED[1]] / bare:.2f}x, "
              f"unrecorded / bare: {best[DISTRIBUTED[2]] / bare:.2f}x")
    print(f"load average now {os.getloadavg()[0]:.2f}")

DISTRIBUTED = ("bare barrier", "distributed lockstep (recorded)",
               "distributed lockstep, no recorder")


def distributed_figures(scenario, args) -> dict:
    """The stepping wall times of the bare barrier, the recorded run and the unrecorded run."""
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        participants = [f"participant{i}" for i in range(len(scenario.names) + 1)]
        out[DISTRIBUTED[0]] = bare_barrier(scenario, participants, Path(tmp), args.hosts)
        run = Path(tmp) / "run"
        argv = [args.scenario, "--mode", "distributed", "--out", str(run), "--hosts",
                args.hosts]
        if args.t_final:
            argv += ["--t-final", str(args.t_final)]
        if run_main(argv) != 0:
            sys.exit("distributed run failed")
        out[DISTRIBUTED[1]] = yaml.safe_load((run / "summary.json").read_text())["wall_s"]
        # the same without the recorder: what recording every message costs
        bare = Path(tmp) / "unrecorded"
        bare.mkdir()
        (bare / "scenario.yaml").write_text(yaml.safe_dump(scenario.data, sort_keys=False))
        last = {}
        with open(os.devnull, "w") as quiet:
            run_distributed(scenario, bare, RunOptions(record=False, hosts=args.hosts),
                            lambda k, wall, *_: last.update(wall=wall), log=quiet)
        out[DISTRIBUTED[2]] = last["wall"]
    return out

if __name__ == "__main__":
    main()
