"""Launch a distributed run: clock, relay, recorder and one process per vehicle.

Every run gets its own ROS_DOMAIN_ID (`cpf_sim.domain`), printed at start so that `cpf topic
...` can attach to it. Each node runs in its own process group; whatever happens (the run
ends, a node fails, Ctrl-C), every process is stopped before this returns: SIGINT, then
SIGTERM, then SIGKILL. The recorder is stopped last so that it finishes a readable file.
"""
from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from .domain import allocate_domain
from .scenario import Scenario


class RunFailed(RuntimeError):
    """A distributed run that did not complete; the message names the cause."""

    pass


@dataclass
class NodeProcess:
    """One node process of a run, with its log file."""

    name: str
    popen: subprocess.Popen
    log: Path

    def tail(self, lines: int = 15) -> str:
        try:
            return "\n".join(self.log.read_text(errors="replace").splitlines()[-lines:])
        except OSError:
            return ""


@dataclass
class Launch:
    """The processes of one run, and how to stop them."""

    procs: list[NodeProcess] = field(default_factory=list)

    def start(self, name: str, args: list[str], env: dict, log_dir: Path,
              stdout=None) -> NodeProcess:
        log = log_dir / f"{name}.log"
        handle = open(log, "w")
        popen = subprocess.Popen([sys.executable, *args], env=env, start_new_session=True,
                                 stdout=stdout or handle, stderr=handle,
                                 stdin=subprocess.DEVNULL, text=True)
        handle.close()
        proc = NodeProcess(name, popen, log)
        self.procs.append(proc)
        return proc

    def stop(self, grace: float = 5.0, order: list[str] | None = None) -> None:
        """Stop every process still running (those named in `order` last, in that order)."""
        order = order or []
        first = [p for p in self.procs if p.name not in order]
        last = [p for name in order for p in self.procs if p.name == name]
        for group in (first, last):
            for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
                alive = [p for p in group if p.popen.poll() is None]
                if not alive:
                    break
                for p in alive:
                    try:
                        os.killpg(p.popen.pid, sig)
                    except ProcessLookupError:
                        pass
                deadline = time.monotonic() + grace
                for p in alive:
                    try:
                        p.popen.wait(timeout=max(0.05, deadline - time.monotonic()))
                    except subprocess.TimeoutExpired:
                        pass


def node_args(module: str, scenario_file: Path, base_dir: Path, *extra: str) -> list[str]:
    return ["-m", module, "--ros-args", "-p", f"scenario_file:={scenario_file}",
            "-p", f"base_dir:={base_dir}", *extra]


def run_distributed(scenario: Scenario, out: Path, progress=None, *, mode: str = "lockstep",
                    rate: float = 1.0, timeout: float = 10.0, log=sys.stderr,
                    record: bool = True, stop_on_divergence: bool = False) -> Path | None:
    """Run the scenario as separate ROS 2 processes; returns the recording's directory.

    `out/scenario.yaml` must hold the resolved scenario (run.py writes it). Raises RunFailed
    with the clock's or the failing node's message when the run does not complete.
    `record=False` (benchmarks only: a run is analysed from its recording) runs without the
    recorder and returns None."""
    scenario_file = (out / "scenario.yaml").resolve()
    base_dir = Path(scenario.file).resolve().parent
    recording = out / "recording"
    log_dir = out / "logs"
    log_dir.mkdir(parents=True, exist_ok=True)
    lease = allocate_domain()
    env = lease.env()
    env["PYTHONUNBUFFERED"] = "1"
    print(f"[cpf] ROS_DOMAIN_ID={lease.domain_id} (attach with: scripts/cpf topic list "
          f"--domain-id {lease.domain_id})", file=log, flush=True)
    launch = Launch()
    recorder_flag = ("-p", f"recorder:={str(record).lower()}")
    try:
        if record:
            launch.start("recorder", node_args("cpf_sim.ros.recorder", scenario_file,
                                               base_dir, "-p", f"output:={recording}"),
                         env, log_dir)
        launch.start("relay", node_args("cpf_sim.ros.relay", scenario_file, base_dir,
                                        *recorder_flag), env, log_dir)
        for name in scenario.names:
            launch.start(name, node_args("cpf_sim.ros.vehicle", scenario_file, base_dir,
                                         "-r", f"__ns:=/{name}", "-p", f"vehicle:={name}",
                                         *recorder_flag), env, log_dir)
        clock = launch.start("clock", node_args(
            "cpf_sim.ros.clock", scenario_file, base_dir, "-p", f"mode:={mode}",
            "-p", f"rate:={float(rate)}", "-p", f"timeout:={float(timeout)}",
            "-p", f"stop_on_divergence:={str(stop_on_divergence).lower()}", *recorder_flag),
            env, log_dir, stdout=subprocess.PIPE)
        _follow_clock(clock, launch, progress)
        code = clock.popen.wait()
        if code != 0:
            raise RunFailed(clock.tail(5) or f"the clock exited with status {code}")
        if not record:
            return None
        # the recorder drains what is still in flight and exits on RunControl DONE
        recorder = next(p for p in launch.procs if p.name == "recorder")
        try:
            recorder.popen.wait(timeout=60)
        except subprocess.TimeoutExpired:
            raise RunFailed("the recorder did not finish within 60 s") from None
        if recorder.popen.returncode != 0:
            raise RunFailed(f"the recorder failed:\n{recorder.tail()}")
        return recording
    finally:
        launch.stop(order=["recorder"])
        lease.release()


def _follow_clock(clock: NodeProcess, launch: Launch, progress) -> None:
    """Relay the clock's progress lines. A node that exits while the clock runs ends the run
    at once (the clock alone would notice only after its timeout): the clock is interrupted
    and the error names the node."""
    failed: list[NodeProcess] = []

    def watch():
        while clock.popen.poll() is None:
            for p in launch.procs:
                if p is not clock and p.popen.poll() not in (None, 0):   # 0: stopped on DONE
                    failed.append(p)
                    os.killpg(clock.popen.pid, signal.SIGINT)
                    return
            time.sleep(0.1)

    watcher = threading.Thread(target=watch, daemon=True)
    watcher.start()
    for line in clock.popen.stdout:
        parts = line.split()
        if len(parts) == 5 and parts[0] == "progress" and progress:
            diverged_at = float(parts[4])
            progress(int(parts[1]), float(parts[2]), int(parts[3]),
                     None if math.isnan(diverged_at) else diverged_at)
    clock.popen.wait()
    watcher.join(timeout=1)
    if failed:
        p = failed[0]
        code = p.popen.returncode
        how = (f"was killed by {signal.Signals(-code).name}" if code < 0
               else f"exited with status {code}")
        raise RunFailed(f"node {p.name} {how} during the run; its log ({p.log}) ends:\n"
                        + p.tail(8))
