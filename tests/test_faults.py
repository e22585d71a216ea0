"""The fault campaign: every attack and fault of the trust issue, against spawned nodes.

- A forger on the run's domain without a key (tests/rogue.py) changes neither γ nor tx, and
  every forged or replayed message is refused, counted and filed apart in the recording.
- The launcher killed with SIGKILL takes every node with it; the domain lease outlives them.
- A paused recorder slows the run and loses nothing; one stalled past the timeout stops it,
  named, and summary.json says what the recording lacks. A base process that hangs is stopped
  and named.
- SIGINT / SIGTERM at any stage: one line, exit 130, no traceback, no orphan.
Bad input (one line, exit 2, no node started) is in tests/test_bad_input.py.
"""
from __future__ import annotations

import fcntl
import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from cpf_sim.inprocess import run_inprocess
from cpf_sim.launch.domain import LOCK_DIR
from cpf_sim.results.series import RunSeries
from cpf_sim.scenario.definition import load_scenario
from processes import NO_FIGURES, RUN_SCENARIO_MODULE, ask_for_stacks, pids_of, stop, sweep

ROOT = Path(__file__).resolve().parents[1]
PAPER = "scenarios/paper_auv3.yaml"
BUSY_SETS = ["events.0.t0=20", "events.0.t1=80"]
BUSY = [PAPER, "--t-final", "100", *[a for s in BUSY_SETS for a in ("--set", s)]]
pytestmark = pytest.mark.ros


@pytest.fixture(scope="module")
def busy_reference():
    """The in-process run of the busy case (tx 304)."""
    series, _ = run_inprocess(load_scenario(ROOT / PAPER, BUSY_SETS, t_final=100.0))
    return series


def long_busy_reference(busy_reference, t_final: int):
    """The busy case in process for `t_final` s (100: `busy_reference`). A lockstep run as
    fast as it goes of 300 s lasts long enough for a forger that joins late to attack it (the
    busy case's 2000 steps take 1-3 s)."""
    if t_final == 100:
        return busy_reference
    return run_inprocess(load_scenario(ROOT / PAPER, BUSY_SETS, t_final=float(t_final)))[0]


@pytest.fixture
def run_dir(tmp_path):
    out = tmp_path / "run"
    yield out
    sweep(str(out))


def alive(run_dir: Path) -> list[int]:
    """The processes whose command line names the run folder (nodes and launcher)."""
    return pids_of(str(run_dir))


class Launch:
    """`python -m cpf_sim.launch.run_scenario ARGS --out RUN_DIR` as a terminal starts it (a
    session of its own, SIGINT at its default); stderr lines are collected as they come."""

    def __init__(self, args: list[str], run_dir: Path, python_flags: tuple[str, ...] = (),
                 figures: bool = False):
        self.proc = subprocess.Popen(
            [sys.executable, *python_flags, *RUN_SCENARIO_MODULE,
             *([] if figures else [NO_FIGURES]), *args,
             "--out", str(run_dir)],
            cwd=ROOT, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True,
            start_new_session=True,
            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
        self.lines: list[str] = []
        self.reader = threading.Thread(target=self._read, daemon=True)
        self.reader.start()

    def _read(self) -> None:
        for line in self.proc.stderr:
            self.lines.append(line.rstrip("\n"))

    def wait_for(self, pattern: str, timeout: float = 120.0) -> re.Match:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for line in list(self.lines):
                found = re.search(pattern, line)
                if found:
                    return found
            if self.proc.poll() is not None and not self.reader.is_alive():
                break
            time.sleep(0.02)
        pytest.fail(f"no line matching {pattern!r}; stderr: {self.lines[-5:]}")

    def step(self) -> int:
        """The last step the progress line shows (-1 before the first)."""
        times = [float(m.group(1)) for line in list(self.lines)
                 for m in re.finditer(r"t = +([0-9.]+) /", line)]
        return round(times[-1] / 0.05) if times else -1

    def wait_for_step(self, step: int, timeout: float = 120.0) -> None:
        deadline = time.monotonic() + timeout
        while self.step() < step and time.monotonic() < deadline and self.proc.poll() is None:
            time.sleep(0.02)
        assert self.step() >= step, f"the run did not reach step {step}: {self.lines[-3:]}"

    def finish(self, timeout: float = 180.0) -> tuple[int, str]:
        try:
            self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            ask_for_stacks(self.proc.pid)      # where it hangs: into stderr and the logs
            stop([self.proc])
            self.reader.join(timeout=10)
            pytest.fail(f"no exit within {timeout:g} s; stderr ends: "
                        + "\n".join(self.lines[-60:]))
        finally:
            stop([self.proc])
        self.reader.join(timeout=5)
        return self.proc.returncode, "\n".join(self.lines)


def pid_of(node: str, run_dir: Path) -> int:
    """The pid of the run's node process running module cpf_sim.ros.<node>."""
    for pid in alive(run_dir):
        try:
            cmd = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if f"cpf_sim.ros.{node}".encode() in cmd:
            return int(pid)
    pytest.fail(f"no {node} process for {run_dir}")


def logs_without_tracebacks(run_dir: Path) -> None:
    for log in (run_dir / "logs").glob("*.log"):
        assert "Traceback" not in log.read_text(errors="replace"), f"{log} holds a traceback"


def filed(summary: dict) -> dict[str, int]:
    return summary["recording"]["rejected"]


# -- a forger holding no key -------------------------------------------------------------------

ATTACKS = {"spoof", "next_sequence", "replay", "delivery", "step", "ack", "status", "control",
           "control_replay", "malformed"}


@pytest.mark.parametrize("clock, seconds, busy_loops, t_final", [
    (["--clock", "realtime", "--rate", "5"], 8.0, 0, 100), ([], 2.0, 0, 300),
    ([], 2.0, 2, 300)], ids=["realtime", "lockstep", "lockstep-cores-busy"])
def test_a_forger_holding_no_key_changes_neither_gamma_nor_tx(run_dir, busy_reference, clock,
                                                             seconds, busy_loops, t_final):
    """Every attack of the fault campaign (docs/security.md), live (realtime × 5: 20 s of wall
    time, the attacks in the middle 8 s; lockstep: as fast as it goes, for 300 s of sim time,
    also with both cores kept busy by two busy loops beside the run, the attacks in 2 s from
    step 300), and the run is the in-process run, bit for bit."""
    reference = long_busy_reference(busy_reference, t_final)
    loops = [subprocess.Popen([sys.executable, "-c", "while True: pass"])
             for _ in range(busy_loops)]
    try:
        _forge_against_a_run(run_dir, reference, clock, seconds, t_final)
    finally:
        for loop in loops:
            loop.kill()
            loop.wait()


def _forge_against_a_run(run_dir: Path, busy_reference, clock: list[str], seconds: float,
                         t_final: int):
    launch = Launch([*BUSY, "--t-final", str(t_final), *clock], run_dir)
    domain = launch.wait_for(r"ROS_DOMAIN_ID=(\d+)").group(1)
    rogue = subprocess.Popen(
        [sys.executable, str(ROOT / "tests" / "rogue.py"), "--vehicles", "auv1", "auv2", "auv3",
         "--from-step", "300", "--seconds", str(seconds), "--replays", "400"],
        env={**os.environ, "ROS_DOMAIN_ID": domain}, stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        code, err = launch.finish(timeout=240)
        try:
            out, rogue_err = rogue.communicate(timeout=60)
        except subprocess.TimeoutExpired:
            os.killpg(rogue.pid, signal.SIGKILL)
            out, rogue_err = rogue.communicate()
    finally:
        stop([rogue])
    assert code == 0, err[-2000:]
    assert "ATTACKS " in out, rogue_err[-3000:]
    sent = json.loads(out.split("ATTACKS ", 1)[1])
    assert set(sent) == ATTACKS and sent["replay"] >= 100, (sent, rogue_err[-2000:])
    series = RunSeries.load(run_dir / "series.npz")
    np.testing.assert_array_equal(series.packets, busy_reference.packets)
    np.testing.assert_array_equal(series.data["gamma"], busy_reference.data["gamma"])
    np.testing.assert_array_equal(series.data["tx"], busy_reference.data["tx"])
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["tx_total"] == len(busy_reference.packets)
    assert summary["recording"]["complete"] is True
    # the relay refused the forged packets (bad tag) and the replays, and said so
    assert summary["rejected"]["bad_mac"] >= 1 and summary["rejected"]["replay"] >= 1
    # every kind of forgery reached the recorder, which filed it apart, by reason
    topics = {t for t, _ in _filed_topics(run_dir)}
    for topic in ("bad_mac/auv1/packets", "replay/auv1/packets", "bad_mac/auv2/inbox",
                  "bad_mac/cpf/step", "bad_mac/cpf/ack", "bad_mac/auv3/status",
                  "bad_mac/cpf/control", "bad_mac/cpf/scenario", "replay/cpf/step",
                  "malformed/auv1/packets", "malformed/cpf/statuses"):
        assert f"/cpf/rejected/{topic}" in topics, sorted(topics)
    assert filed(summary)["replay"] >= 100 and filed(summary)["bad_mac"] >= 100
    # the vehicles refused forged Steps and Deliveries, and counted them
    assert series.data["rx_rejected"][-1].sum() > busy_reference.data["rx_rejected"][-1].sum()
    refused = re.search(r"refused (\d+) control messages",
                        (run_dir / "logs" / "base.log").read_text())
    assert refused and int(refused.group(1)) >= sent["ack"] // 2
    logs_without_tracebacks(run_dir)


def test_a_forger_holding_no_key_cannot_steer_an_async_run(run_dir, busy_reference):
    """The same attacks against an async run (/clock at 5x, 20 s of wall time): it completes,
    every forgery and replay is refused and counted where the lockstep run refuses it (the
    relay, the vehicles, the clock, the recorder), and nothing forged is applied: gamma stays
    within 5 of the in-process run's (a forged gamma is 1e6; an async run is not
    bit-identical to any other, docs/running.md)."""
    launch = Launch([*BUSY, "--clock", "async", "--rate", "5"], run_dir)
    domain = launch.wait_for(r"ROS_DOMAIN_ID=(\d+)").group(1)
    rogue = subprocess.Popen(
        [sys.executable, str(ROOT / "tests" / "rogue.py"), "--vehicles", "auv1", "auv2", "auv3",
         "--from-step", "300", "--seconds", "6", "--replays", "400"],
        env={**os.environ, "ROS_DOMAIN_ID": domain}, stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        code, err = launch.finish(timeout=240)
        out, rogue_err = rogue.communicate(timeout=60)
    finally:
        stop([rogue])
    assert code == 0, err[-2000:]
    sent = json.loads(out.split("ATTACKS ", 1)[1])
    assert set(sent) == ATTACKS and sent["replay"] >= 100, (sent, rogue_err[-2000:])
    series = RunSeries.load(run_dir / "series.npz")
    assert np.abs(series.data["gamma"] - busy_reference.data["gamma"]).max() < 5.0
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["recording"]["complete"] is True
    assert summary["rejected"]["bad_mac"] >= 1 and summary["rejected"]["replay"] >= 1
    topics = {t for t, _ in _filed_topics(run_dir)}
    for topic in ("bad_mac/auv1/packets", "replay/auv1/packets", "bad_mac/auv2/inbox",
                  "bad_mac/cpf/step", "bad_mac/cpf/ack", "bad_mac/auv3/status",
                  "bad_mac/cpf/control", "malformed/auv1/packets"):
        assert f"/cpf/rejected/{topic}" in topics, sorted(topics)
    assert series.data["rx_rejected"][-1].sum() > busy_reference.data["rx_rejected"][-1].sum()
    refused = re.search(r"refused (\d+) control messages",
                        (run_dir / "logs" / "base.log").read_text())
    assert refused and int(refused.group(1)) >= sent["ack"] // 2
    logs_without_tracebacks(run_dir)


def _filed_topics(run_dir: Path):
    from cpf_sim.recording.reader import open_bag
    bag = open_bag(run_dir / "recording")
    return [(t, n) for t, n in bag.topic_counts().items() if t.startswith("/cpf/rejected/")]


# -- the launcher killed ------------------------------------------------------------------------

def test_a_killed_launcher_takes_every_node_and_holds_the_domain_until_they_are_gone(run_dir):
    launch = Launch([PAPER, "--vehicles-per-process", "1"], run_dir)   # six processes
    domain = int(launch.wait_for(r"ROS_DOMAIN_ID=(\d+)").group(1))
    launch.wait_for(r"t = ")
    keys = {m.group(1) for pid in alive(run_dir)
            for m in [re.search(rb"keys_file:=([^\0]+)", Path(f"/proc/{pid}/cmdline")
                                .read_bytes())] if m}
    assert keys and all(re.fullmatch(rb"/dev/fd/\d+", k) for k in keys), \
        "each node reads its keys from a memory file it inherited, never from disk"
    assert len(alive(run_dir)) >= 6
    os.kill(launch.proc.pid, signal.SIGKILL)          # the launcher alone, as the OOM killer
    lock = open(LOCK_DIR / f"{domain}.lock", "w")
    deadline = time.monotonic() + 15
    try:
        while True:
            try:
                fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except OSError:
                assert time.monotonic() < deadline, f"still alive: {alive(run_dir)}"
                time.sleep(0.05)
        assert alive(run_dir) == [], "the lease was free while a node of the run lived"
    finally:
        lock.close()
        launch.finish(timeout=10)


# -- the recorder paused -----------------------------------------------------------------------

def pause(pid: int, seconds: float) -> None:
    os.kill(pid, signal.SIGSTOP)
    try:
        time.sleep(seconds)
    finally:
        os.kill(pid, signal.SIGCONT)


def test_a_paused_recorder_slows_the_run_and_the_recording_lacks_nothing(run_dir,
                                                                         busy_reference):
    """Paused 5 s mid-run and 6 s at the end (docs/running.md: a recorder that falls behind slows
    the run): below the 10 s timeout."""
    launch = Launch(BUSY, run_dir)
    launch.wait_for_step(500)
    recorder = pid_of("recorder", run_dir)
    pause(recorder, 5.0)
    launch.wait_for_step(1700)
    pause(recorder, 6.0)
    code, err = launch.finish()
    assert code == 0, err[-2000:]
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["recording"]["complete"] is True and summary["recording"]["end"] == "DONE"
    series = RunSeries.load(run_dir / "series.npz")
    np.testing.assert_array_equal(series.packets, busy_reference.packets)
    np.testing.assert_array_equal(series.data["gamma"], busy_reference.data["gamma"])
    from cpf_sim.recording.reader import open_bag
    counts = open_bag(run_dir / "recording").topic_counts()
    steps = len(busy_reference.data["gamma"])
    assert counts["/cpf/step"] == steps
    for i, name in enumerate(["auv1", "auv2", "auv3"]):
        assert counts[f"/{name}/status"] == steps
        own = int(busy_reference.data["tx"][-1, i] + busy_reference.data["echoes"][-1, i])
        assert counts.get(f"/{name}/packets", 0) == own


def test_a_paused_recorder_of_an_async_run_loses_nothing(run_dir):
    """An async run has no barrier to slow: a recorder paused 4 s mid-run must still record
    every step of every vehicle (the writers' reliable history holds them meanwhile), and the
    vehicles go on stepping."""
    launch = Launch([*BUSY, "--clock", "async", "--rate", "5"], run_dir)
    launch.wait_for_step(600)
    pause(pid_of("recorder", run_dir), 4.0)
    code, err = launch.finish(timeout=240)
    assert code == 0, err[-2000:]
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["recording"]["complete"] is True and summary["steps"] == 2001
    from cpf_sim.recording.reader import open_bag
    counts = open_bag(run_dir / "recording").topic_counts()
    for name in ["auv1", "auv2", "auv3"]:
        assert counts[f"/{name}/status"] == 2001
        assert summary["vehicles"][name]["timing"]["steps"] == 2001
    logs_without_tracebacks(run_dir)


def test_a_recorder_stalled_past_the_timeout_stops_the_run_and_names_it(run_dir):
    launch = Launch(BUSY, run_dir)
    launch.wait_for_step(400)
    recorder = pid_of("recorder", run_dir)
    pause(recorder, 13.0)
    code, err = launch.finish()
    assert code == 1
    assert re.search(r"run failed: .*the recorder has recorded up to step \d+", err), err
    summary = json.loads((run_dir / "summary.json").read_text())
    rec = summary["recording"]
    assert rec["complete"] is False and rec["end"] == "ABORTED" and "recorder" in rec["reason"]
    assert rec["missing"] and summary["steps"] < 2001
    logs_without_tracebacks(run_dir)


def test_a_base_process_that_hangs_is_stopped_and_named(run_dir):
    """The base process stops for good mid-run (SIGSTOP: it neither steps nor prints, like a
    process stuck in C): the launcher finds it silent, stops it, names it, and leaves nothing."""
    launch = Launch(BUSY, run_dir)
    launch.wait_for_step(200)
    os.kill(pid_of("base", run_dir), signal.SIGSTOP)
    code, err = launch.finish(timeout=120)
    assert code == 1, err[-2000:]
    assert re.search(r"run failed: the base process \(clock and relay\) printed nothing for "
                     r"30 s: it hangs", err), err[-2000:]
    assert "[cpf] killed, as they did not stop: base" in err
    assert alive(run_dir) == [], "an orphaned process"
    rec = json.loads((run_dir / "summary.json").read_text())["recording"]
    assert rec["complete"] is False and rec["missing"]


# -- interrupts ---------------------------------------------------------------------------------

def interrupt_at(launch: Launch, run_dir: Path, stage: str) -> None:
    """Wait until the run is in `stage`."""
    if stage == "import":
        # -X importtime (below) reports each import as it ends: a submodule of numpy means
        # numpy, and cpf's modules after it, are still being imported, however fast the machine
        launch.wait_for(r"^import time:.*\| +numpy\.")
    elif stage == "start-up":
        launch.wait_for(r"ROS_DOMAIN_ID=")
        time.sleep(0.5)                  # the nodes are starting
    elif stage == "stepping":
        launch.wait_for(r"t = ")
        time.sleep(1.0)
    elif stage == "analysis":            # the recording is closed, summary.json not yet written
        launch.wait_for(r"writing the run folder from")
        assert not (run_dir / "summary.json").exists()


@pytest.mark.parametrize("stage, sig", [
    ("import", signal.SIGINT), ("start-up", signal.SIGINT), ("stepping", signal.SIGTERM),
    ("analysis", signal.SIGINT)])
def test_an_interrupt_at_any_stage_is_one_line_and_exit_130(run_dir, stage, sig):
    # the analysis of a 40 s run with its figures takes seconds: time enough to interrupt it
    analysis = stage == "analysis"
    launch = Launch([PAPER, *(["--t-final", "40"] if analysis else [])], run_dir,
                    ("-X", "importtime") if stage == "import" else (), figures=analysis)
    interrupt_at(launch, run_dir, stage)
    os.killpg(launch.proc.pid, sig)                 # a terminal signals the whole group
    code, err = launch.finish(timeout=60)
    assert code == 130, err
    assert "Traceback" not in err and err.count("[cpf] interrupted") == 1, err
    line = next(x for x in err.splitlines() if "[cpf] interrupted" in x)
    assert alive(run_dir) == [], "an orphaned process"
    for named in re.findall(r"(/\S*/recording)\b", line):       # only a recording that exists
        assert any(Path(named).glob("*.mcap")), f"names a missing recording: {line}"
    if stage == "import":
        assert line == "[cpf] interrupted while starting: nothing was run"
    if stage == "analysis":
        assert "scripts/cpf bag plot" in line and not (run_dir / "summary.json").exists()
        command = line.split(": ", 1)[1].split(" writes")[0].split()
        assert command[:3] == ["scripts/cpf", "bag", "plot"]
        done = subprocess.run([str(ROOT / command[0]), *command[1:]], capture_output=True,
                              text=True, timeout=120)
        assert done.returncode == 0, done.stderr
        summary = json.loads((run_dir / "summary.json").read_text())
        assert summary["recording"]["complete"] is True and summary["steps"] == 801


def node_pid(node: str, run_dir: Path) -> int:
    """The pid of the run's process of module cpf_sim.ros.<node>, as soon as it exists."""
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        for pid in alive(run_dir):
            try:
                if f"cpf_sim.ros.{node}".encode() in Path(f"/proc/{pid}/cmdline").read_bytes():
                    return pid
            except OSError:
                continue
        time.sleep(0.01)
    pytest.fail(f"no {node} process for {run_dir}")


@pytest.mark.parametrize("node, log, sig, when", [
    ("base", "base", signal.SIGINT, "start-up"), ("base", "base", signal.SIGTERM, "stepping"),
    ("recorder", "recorder", signal.SIGTERM, "start-up"),
    ("vehicle", "auv2", signal.SIGINT, "stepping")])
def test_a_node_process_names_the_signal_that_stops_it_in_one_line(run_dir, node, log, sig,
                                                                   when):
    """The signal sent to one node process (not the launcher), while it starts (imports,
    setting up its nodes: the signal is taken as soon as its handlers are in place) or
    while it steps: its log says so in one line, without a traceback, and the run fails
    naming it (it was a KeyboardInterrupt, or an RCLError of a publisher whose context
    rclpy's own handler had shut down)."""
    launch = Launch([PAPER, "--vehicles-per-process", "1"], run_dir)    # auv2's own process
    if when == "stepping":
        launch.wait_for_step(100)
    os.kill(node_pid(node, run_dir), sig)
    code, err = launch.finish(timeout=120)
    assert code == 1, err[-2000:]
    assert "run failed" in err and "Traceback" not in err, err[-2000:]
    text = (run_dir / "logs" / f"{log}.log").read_text(errors="replace")
    stopped = [line for line in text.splitlines() if "stopped by" in line]
    label = "vehicle" if node == "vehicle" else node
    # at start-up the signal may come once the process loops (its handshake) on a fast machine
    stages = ("starting", "running") if when == "start-up" else ("running",)
    assert stopped in ([f"[{label}] stopped by {sig.name} while {stage}"] for stage in stages), \
        text[-3000:]
    logs_without_tracebacks(run_dir)
    assert alive(run_dir) == [], "an orphaned process"


# -- two runs on one folder ---------------------------------------------------------------------

def test_two_distributed_runs_on_one_out_one_is_refused_before_any_node(run_dir):
    """(In-process pairs, released at one instant: tests/test_bad_input.py.)"""
    first, second = (Launch([PAPER, "--t-final", "2"], run_dir) for _ in range(2))
    results = sorted([first.finish(timeout=120), second.finish(timeout=120)])
    (ok, _), (code, err) = results
    assert (ok, code) == (0, 2), results
    assert "run folder refused" in err and "ROS_DOMAIN_ID" not in err
    assert (run_dir / "summary.json").is_file() and alive(run_dir) == []
