"""Launch a distributed run: the base process (clock and relay), the recorder, and one process
per vehicle (or per K vehicles).

Every run gets its own ROS_DOMAIN_ID (`cpf_sim.launch.domain`), printed at start so that `cpf topic
...` can attach to it. Each node runs in its own process group; whatever happens (the run
ends, a node fails, Ctrl-C), every process is stopped before this returns (`Launch.stop`,
`cpf_sim.launch.processes`). The recorder is stopped last so that it finishes a readable file.
No wait is unbounded: the clock prints a line at least once a second while its loop runs
(`cpf_sim.ros.clock_lines`), so a base process that falls silent hangs, and is stopped and
named.
"""
from __future__ import annotations

import math
import os
import queue
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from cpf_sim.keys.key_file import RunKeys
from cpf_sim.launch.domain import allocate_domain
from cpf_sim.launch.hosts import LocalHosts, NetnsHosts, make_hosts
from cpf_sim.launch.options import RunOptions
from cpf_sim.launch.processes import Launch, NodeProcess
from cpf_sim.modes import ClockMode, ExitStatus, TimeSource
from cpf_sim.ros import clock_lines
from cpf_sim.scenario.definition import Scenario

__all__ = ["RunFailed", "RunFiles", "run_distributed"]


class RunFailed(RuntimeError):
    """A distributed run that did not complete; the message names the cause."""


@dataclass(frozen=True)
class RunFiles:
    """What every node of a run is given: the resolved scenario, the folder the files it
    names are found in, and its host's keys (a memory file it inherits, named by path)."""

    scenario: Path
    base_dir: Path
    keys: RunKeys

    def args(self, module: str, *extra: str, before: tuple[str, ...] = (),
             keys_fd: int) -> list[str]:
        """The command line of node process `module` (`before`: its arguments that are not
        ROS arguments; `keys_fd`: its keys, `RunKeys.fd`)."""
        return ["-m", module, *before, "--ros-args", "-p", f"scenario_file:={self.scenario}",
                "-p", f"base_dir:={self.base_dir}", "-p", f"keys_file:={RunKeys.path(keys_fd)}",
                *extra]


def run_distributed(scenario: Scenario, out: Path, options: RunOptions, progress=None, *,
                    log=sys.stderr) -> Path | None:
    """Run the scenario as separate ROS 2 processes, as `options` say; returns the recording's
    directory (None with `options.record` False: benchmarks only, as a run is analysed from
    its recording).

    `out/scenario.yaml` must hold the resolved scenario (run_scenario.py writes it). A fresh
    key set is made for the run unless `options.keys` names pre-provisioned keys. The vehicles
    of `options.remote` are not started here: they join from elsewhere (`run_vehicle.sh`) on
    the run's domain within `options.join_timeout` s. `progress(step, wall_s, data_packets,
    diverged_at)` is called with the clock's progress. Raises RunFailed with the clock's or
    the failing node's message when the run does not complete."""
    log_dir = out / "logs"
    log_dir.mkdir(parents=True, exist_ok=True)
    started_here = len(scenario.names) - len(options.remote)
    with RunKeys(scenario.names, options.keys) as keys, \
            allocate_domain(options.domain_id, exact=options.domain_id is not None) as lease, \
            make_hosts(options.hosts, scenario.names, out / "hosts", remote=bool(options.remote),
                       processes=2 + (options.view is not None)
                       + _vehicle_processes(options, started_here)) as places:
        env = lease.env()
        env["PYTHONUNBUFFERED"] = "1"
        print(f"[cpf] ROS_DOMAIN_ID={lease.domain_id} (attach with: scripts/cpf topic list "
              f"--domain-id {lease.domain_id})", file=log, flush=True)
        for line in [*places.describe(), *_joining(options, lease.domain_id)]:
            print(f"[cpf] {line}", file=log, flush=True)
        files = RunFiles((out / "scenario.yaml").resolve(),
                         Path(scenario.file).resolve().parent, keys)
        launch = Launch(log_dir, env, keep_fds=(lease.fd,), hosts=places)
        try:
            recording = out / "recording" if options.record else None
            _start_nodes(launch, scenario, files, recording, options)
            if options.view is not None:
                _start_viewer(launch, files, options, log)
            clock = launch.start("base", files.args(            # the clock and the relay
                _base_module(options), *_clock_parameters(options, started_here),
                keys_fd=(fd := keys.fd())),
                stdout=subprocess.PIPE, fds=(fd,))
            # silent at most while it starts, or paces a real-time step, and CLOCK_SILENCE_S
            pauses = (options.join_timeout, options.step_pause_s(scenario.dt))
            code = _follow_clock(clock, launch, _removing_keys(keys, progress), log, pauses)
            if code != ExitStatus.DONE:
                raise RunFailed(clock.tail(5) or f"the clock exited with status {code}")
            return _after_the_end(launch, recording, log)
        finally:
            _stop_all(launch, places, log)


def _base_module(options: RunOptions) -> str:
    """The base process: the lockstep clock and relay, or an async run's."""
    return "cpf_sim.ros.async_base" if options.clock is ClockMode.ASYNC else "cpf_sim.ros.base"


def _async_parameters(options: RunOptions) -> list[str]:
    """An async run's nodes on /clock (`use_sim_time`) unless ROS time is the wall clock."""
    if options.clock is not ClockMode.ASYNC:
        return []
    return ["-p", f"time:={options.time.value}",
            *(["-p", "use_sim_time:=true"] if options.time is TimeSource.SIM else [])]


def _vehicle_processes(options: RunOptions, started_here: int) -> int:
    """The vehicle processes this host starts for `started_here` vehicles."""
    return math.ceil(started_here / options.per_process(started_here)) if started_here else 0


def _run_vehicle_processes(options: RunOptions, started_here: int) -> int:
    """The run's vehicle processes: this host's, and a remote vehicle's each."""
    return _vehicle_processes(options, started_here) + len(options.remote)


def _clock_parameters(options: RunOptions, started_here: int) -> list[str]:
    """The ROS parameters of the base process's clock and relay (`cpf_sim.ros.base`): in
    lockstep, each waits for one Step reader or StatusBatch writer per vehicle process."""
    processes = _run_vehicle_processes(options, started_here)
    if options.clock is ClockMode.ASYNC:
        return ["-p", f"rate:={float(options.rate)}", *_async_parameters(options),
                "-p", f"timeout:={float(options.step_timeout)}",
                "-p", f"startup_timeout:={float(options.join_timeout)}",
                "-p", f"recorder:={str(options.record).lower()}"]
    return ["-p", f"clock:={options.clock.value}", "-p", f"rate:={float(options.rate)}",
            "-p", f"timeout:={float(options.step_timeout)}",
            "-p", f"startup_timeout:={float(options.join_timeout)}",
            "-p", f"stop_on_divergence:={str(options.stop_on_divergence).lower()}",
            "-p", f"recorder:={str(options.record).lower()}",
            "-p", f"vehicle_processes:={processes}"]


def _stop_all(launch: Launch, places: LocalHosts | NetnsHosts, log) -> None:
    """Every process stopped (the recorder last), and said so if one had to be killed."""
    launch.stop(order=["recorder"])
    if launch.killed:
        print(f"\n[cpf] killed, as they did not stop: {', '.join(launch.killed)} (asked "
              f"first for their threads' stacks, at the end of their logs in {launch.log_dir})",
              file=log, flush=True)
    traffic = places.traffic()
    if traffic:
        print("[cpf] bridge traffic, MB received/sent: " + ", ".join(
            f"{h} {rx / 1e6:.2f}/{tx / 1e6:.2f}" for h, (rx, tx) in traffic.items()),
            file=log, flush=True)


def _joining(options: RunOptions, domain_id: int) -> list[str]:
    """What a remote vehicle's host must run, said once per vehicle."""
    clock = (f" --clock async --time {options.time.value}"
             if options.clock is ClockMode.ASYNC else "")
    return [f"waiting up to {options.join_timeout:g} s for {name} to join: "
            f"scripts/run_vehicle.sh SCENARIO {name} --domain-id {domain_id} --keys "
            f"{name}.keys{clock} (this run's scenario and options, and that host's key file)"
            for name in options.remote]


def _removing_keys(keys: RunKeys, progress):
    """`progress`, which first closes the keys' memory files: the clock steps only once every
    node is ready, so each has read its keys."""
    def on_progress(*args):
        keys.remove()
        if progress:
            progress(*args)
    return on_progress


def _start_nodes(launch: Launch, scenario: Scenario, files: RunFiles, recording: Path | None,
                 options: RunOptions) -> None:
    """The recorder (when `recording`) and the vehicles not `options.remote`, K to a process
    (`options.per_process`; one: the single-vehicle command line, `-r __ns:=/NAME
    -p vehicle:=NAME`)."""
    recorder_flag = ("-p", f"recorder:={str(recording is not None).lower()}")
    names = [n for n in scenario.names if n not in options.remote]
    per_process = options.per_process(len(names))
    if recording is not None:
        fd = files.keys.fd()
        # a lockstep run's statuses: one StatusBatch writer per vehicle process
        batches = 0 if options.clock is ClockMode.ASYNC \
            else _run_vehicle_processes(options, len(names))
        launch.start("recorder", files.args("cpf_sim.ros.recorder", "-p",
                                            f"output:={recording}", "-p",
                                            f"status_batches:={batches}", keys_fd=fd),
                     fds=(fd,))
    module = "cpf_sim.ros.async_vehicle" if options.clock is ClockMode.ASYNC \
        else "cpf_sim.ros.vehicle"
    recorder_flag = (*recorder_flag, *_async_parameters(options))
    for group in (names[i:i + per_process] for i in range(0, len(names), per_process)):
        fd = files.keys.fd(group)           # only these vehicles' keys
        if len(group) == 1:
            args = files.args(module, "-r", f"__ns:=/{group[0]}",
                              "-p", f"vehicle:={group[0]}", *recorder_flag, keys_fd=fd)
        else:
            args = files.args(module, *recorder_flag, before=tuple(group),
                              keys_fd=fd)
        launch.start("+".join(group) if len(group) <= 2 else f"{group[0]}..{group[-1]}",
                     args, vehicles=tuple(group), fds=(fd,))


VIEWER = "viewer"      # the viewer's process: read-only, so its failure is not the run's


def _start_viewer(launch: Launch, files: RunFiles, options: RunOptions, log) -> None:
    """The viewer (`cpf_sim.ros.viewer`): no keys, no part in the lockstep."""
    launch.start(VIEWER, ["-m", "cpf_sim.ros.viewer", "--ros-args",
                          "-p", f"scenario_file:={files.scenario}",
                          "-p", f"base_dir:={files.base_dir}",
                          "-p", f"host:={options.view_host}",
                          "-p", f"port:={options.view_port}"])
    print(f"[cpf] live view: ws://{options.view_host}:{options.view_port} (Foxglove: Open "
          "connection, Foxglove WebSocket; layout docs/foxglove/cpf.json)", file=log,
          flush=True)


def _wait_for_recorder(launch: Launch, recording: Path) -> Path:
    """The recorder drains what is still in flight and exits once the run has ended."""
    recorder = next(p for p in launch.procs if p.name == "recorder")
    try:
        recorder.popen.wait(timeout=60)
    except subprocess.TimeoutExpired:
        raise RunFailed("the recorder did not finish within 60 s") from None
    if recorder.popen.returncode != 0:
        raise RunFailed(f"the recorder failed:\n{recorder.tail()}")
    return recording


# the clock prints at least once a second while its loop runs (ros/clock.py HEARTBEAT_S)
CLOCK_SILENCE_S = 30.0
# after its `end`, the base process drains (ros/runtime.py DRAIN_S = 10 s) and tears down
END_GRACE_S = 30.0


def _follow_clock(clock: NodeProcess, launch: Launch, progress, log,
                  pauses: tuple[float, float] = (0.0, 0.0)) -> int:
    """Relay the clock's progress lines (`cpf_sim.ros.clock_lines`) until the base process
    exits; returns its exit status. A node that exits while the clock runs ends the run at
    once (the clock alone would notice only after its timeout): the clock is interrupted and
    the error names the node. A base process silent for CLOCK_SILENCE_S hangs (`pauses`: the
    longer silences allowed before its first line and between steps): it is stopped and
    named. One that does not exit within END_GRACE_S of the run's `end`, or fails after it,
    is reported, and the run keeps the status the clock gave at its `end`. A line that is not
    of the protocol is reported and skipped."""
    failed = _watch_nodes(clock, launch)
    lines: queue.Queue[str | None] = queue.Queue()
    threading.Thread(target=_read_lines, args=(clock.popen.stdout, lines), daemon=True).start()
    ended: ExitStatus | None = None
    silence = pauses[0] + CLOCK_SILENCE_S           # before its first line
    while True:
        try:
            text = lines.get(timeout=silence)
        except queue.Empty:
            if (status := _silent(clock, launch, ended, bool(failed), silence, log)) is None:
                break
            return status
        if text is None:
            break
        silence = pauses[1] + CLOCK_SILENCE_S
        line = _parsed(text, clock, log)
        if isinstance(line, clock_lines.Progress) and progress:
            progress(line.step, line.wall_s, line.data_packets, line.diverged_at)
        elif isinstance(line, clock_lines.End):
            ended, silence = line.status, END_GRACE_S
    if failed:
        raise _node_failed(failed[0])
    code = clock.popen.wait()
    if ended is not None and code != ended:       # its teardown failed: the run stands
        print(f"[cpf] the base process exited with status {code} after the run's end; see "
              f"{clock.log}", file=log, flush=True)
        return ended
    return code


def _parsed(text: str, clock: NodeProcess, log) -> clock_lines.Line | None:
    """The clock's line `text`, or None (said on `log`) when it is not of the protocol."""
    try:
        return clock_lines.parse(text)
    except clock_lines.MalformedLine as exc:
        print(f"\n[cpf] skipped a line of the base process that is not of the clock's "
              f"protocol: {exc} (see {clock.log})", file=log, flush=True)
        return None


def _silent(clock: NodeProcess, launch: Launch, ended: ExitStatus | None, failed: bool,
            silence: float, log) -> ExitStatus | None:
    """The base process printed nothing for `silence` s: it is stopped. Returns the status of
    a run that had ended, None when a node had failed (the caller names it); else the run
    fails, as the base process hangs."""
    launch.stop_one(clock)
    if ended is not None:
        print(f"\n[cpf] the base process did not exit within {END_GRACE_S:g} s of the "
              f"run's end; its stacks are at the end of {clock.log}", file=log, flush=True)
        return ended
    if not failed:
        raise RunFailed(f"the base process (clock and relay) printed nothing for "
                        f"{silence:g} s: it hangs; its log ({clock.log}) ends:\n"
                        + (clock.tail(30) or "(the log is empty)")) from None
    return None


def _node_failed(p: NodeProcess) -> RunFailed:
    return RunFailed(f"{p.what} {_how_it_ended(p)} during the run; its log ({p.log}) ends:\n"
                     + p.tail(8))


def _after_the_end(launch: Launch, recording: Path | None, log) -> Path | None:
    """The recording once the recorder has finished (when recording); a process that failed
    after the run's end is named, and the run stays complete."""
    if recording is not None:
        _wait_for_recorder(launch, recording)
    for p in launch.procs:
        if p.name == VIEWER and p.popen.poll() is not None:
            print(f"\n[cpf] the live view's viewer {_how_it_ended(p)}; the run does not "
                  f"depend on it (its log: {p.log})", file=log, flush=True)
        elif p.popen.poll() not in (None, 0):
            print(f"\n[cpf] {p.what} {_how_it_ended(p)} after the run's end", file=log,
                  flush=True)
    return recording


def _how_it_ended(p: NodeProcess) -> str:
    code = p.popen.returncode
    return f"was killed by {signal.Signals(-code).name}" if code < 0 else \
        f"exited with status {code}"


def _read_lines(stream, lines: queue.Queue) -> None:
    for line in stream:
        lines.put(line)
    lines.put(None)                                  # the process closed its stdout: it ended


def _watch_nodes(clock: NodeProcess, launch: Launch) -> list[NodeProcess]:
    """The nodes that failed while the clock runs (filled by a thread, which interrupts the
    clock on the first)."""
    failed: list[NodeProcess] = []

    def watch():
        while clock.popen.poll() is None:
            for p in launch.procs:
                if p is not clock and p.name != VIEWER and \
                        p.popen.poll() not in (None, ExitStatus.DONE):
                    failed.append(p)
                    os.killpg(clock.popen.pid, signal.SIGINT)
                    return
            time.sleep(0.1)

    threading.Thread(target=watch, daemon=True).start()
    return failed
