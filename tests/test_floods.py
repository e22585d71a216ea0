"""The recorder is no amplifier, and floods are named.

- What the recorder stores of what it refuses is bounded (record_bounds), every message is
  counted; a repeated RelayStats is the relay's, a replayed older one is not.
- Against spawned runs: forged odometry and a flood on a topic of no run change nothing of
  summary.json; 256 KB floods on a run topic leave the recorder's memory and the recording
  bounded; a run that stalls while refused messages pour in aborts naming the topic and rate.
"""
from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from cpf_msgs.msg import RelayStats

from cpf_coordination.auth import KeySet
from cpf_msgs_py import topics
from cpf_msgs_py.signing import Trust
from cpf_sim.recording.reader import open_bag
from cpf_sim.ros.record_bounds import BUDGET, FloodMeter, StorageBound
from cpf_sim.ros.record_checks import REPEAT, RecordingChecks
from processes import RUN_SCENARIO, stop, sweep
from test_faults import ROOT, Launch, alive, pid_of

pytestmark = pytest.mark.ros

SHORT = ["scenarios/paper_auv3.yaml", "--t-final", "20"]       # 401 steps


@pytest.fixture
def run_dir(tmp_path):
    out = tmp_path / "run"
    yield out
    sweep(str(out))


# -- the bounds, alone ---------------------------------------------------------------------------

def test_the_bound_stores_the_first_n_then_one_in_m_and_counts_all():
    bound = StorageBound(first=3, every=10, budget=10**9)
    kept = [bound.keep("bad_mac", "/cpf/step", 100) for _ in range(43)]
    # the first 3, then the 10th, 20th, 30th and 40th beyond them
    assert [i for i, k in enumerate(kept) if k] == [0, 1, 2, 12, 22, 32, 42]
    assert bound.keep("replay", "/cpf/step", 100)          # each (reason, topic) its own
    assert bound.received() == {"bad_mac": 43, "replay": 1}
    assert json.loads(bound.as_json())["bad_mac"]["/cpf/step"] == [43, 7]


def test_the_bound_stores_no_more_than_its_bytes_and_the_runs_allowance_outside_them():
    bound = StorageBound(first=100, every=1, budget=1000)
    assert sum(bound.keep("bad_mac", "/cpf/ack", 300) for _ in range(10)) == 3
    # the run's own odometry (its allowance) is stored however full the budget is
    assert all(bound.keep("unverified", "/auv1/odom", 300, allowance=5) for _ in range(5))
    assert not bound.keep("unverified", "/auv1/odom", 300, allowance=5)


def test_the_flood_meter_names_the_fastest_topics_over_its_threshold():
    meter = FloodMeter(threshold=100)
    assert meter.floods(0.0) == []
    for _ in range(5000):
        meter.count("/cpf/step")
    for _ in range(50):
        meter.count("/cpf/ack")
    assert meter.floods(2.0) == [("/cpf/step", 2500)]
    assert meter.floods(3.0) == [] and meter.peak["/cpf/step"] == 2500


def test_a_repeated_relay_stats_is_the_relays_and_an_older_one_again_a_replay():
    """The relay publishes the same RelayStats again while a step waits (report_waiting): a
    repeat of the last one is genuine; an older one sent again would take the counters back."""
    keys = dataclasses.replace(KeySet.generate(["auv1"]), nonce=bytes(16))
    checks = RecordingChecks(["auv1"], 0.05, keys)
    check = checks.checker(topics.RELAY_STATS)
    base = Trust(keys, ["auv1"])
    first = base.seal(RelayStats(step=3, received=10, waiting_for=["auv1"]), topics.RELAY_STATS)
    second = base.seal(RelayStats(step=4, received=12), topics.RELAY_STATS)
    assert check(first) == ""
    assert check(first) == REPEAT and check(first) == REPEAT
    assert check(second) == ""
    assert check(first) == "replay"
    assert check(second) == REPEAT
    # elsewhere a message carried twice is a replay
    step_check = checks.checker(topics.STEP)
    from cpf_msgs.msg import Step
    step = base.seal(Step(step=1, vehicles=["auv1"], inbox_counts=[0]), topics.STEP)
    assert step_check(step) == "" and step_check(step) == "replay"
    # a Step far longer than the run's is refused before its tag is computed
    assert step_check(step + bytes(300)) == "malformed"


# -- against spawned runs ------------------------------------------------------------------------

class Flooder:
    """tests/flood.py on the run's domain; stopped in `close` whatever happened."""

    def __init__(self, domain: str, *args: str):
        self.proc = subprocess.Popen(
            [sys.executable, str(ROOT / "tests" / "flood.py"), *args],
            env={**os.environ, "ROS_DOMAIN_ID": domain}, stdout=subprocess.PIPE,
            stderr=subprocess.PIPE, text=True, start_new_session=True)
        self.lines: list[str] = []
        self.reader = threading.Thread(target=lambda: self.lines.extend(self.proc.stderr),
                                       daemon=True)
        self.reader.start()

    def started(self) -> bool:
        """Whether the flood is under way (its first line)."""
        return any(line.startswith("flood:") for line in list(self.lines))

    def report(self, timeout: float = 120.0) -> dict:
        try:
            self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait()
        out = self.proc.stdout.read()
        self.reader.join(timeout=5)
        assert "FLOOD " in out, "".join(self.lines)[-2000:]
        return json.loads(out.split("FLOOD ", 1)[1])

    def close(self) -> None:
        stop([self.proc])


class PeakRss:
    """The highest resident set size of a process, sampled while `poll()` is called."""

    def __init__(self, pid: int):
        self.pid, self.mb = pid, 0.0

    def poll(self) -> None:
        try:
            text = Path(f"/proc/{self.pid}/status").read_text()
        except OSError:
            return
        found = re.search(r"VmRSS:\s+(\d+) kB", text)
        if found:
            self.mb = max(self.mb, int(found.group(1)) / 1024)


def inprocess_summary(out: Path, args: list[str]) -> dict:
    done = subprocess.run([*RUN_SCENARIO, *args,
                           "--mode", "inprocess", "--out", str(out)], cwd=ROOT,
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads((out / "summary.json").read_text())


RUN_ONLY = {"mode", "wall_s", "rtf", "recording"}      # what only a distributed run has


def run_facts(summary: dict, refused_steps: bool = False) -> dict:
    """summary.json without what only a distributed run has (and, for a run whose vehicles
    refused forged Steps, without the count of what they refused)."""
    out = {k: v for k, v in summary.items() if k not in RUN_ONLY}
    if refused_steps:
        out["vehicles"] = {n: {k: v for k, v in s.items() if k != "rx_rejected"}
                           for n, s in out["vehicles"].items()}
    return out


def test_forged_odometry_and_a_flood_on_no_run_topic_change_nothing_of_summary_json(
        run_dir, tmp_path):
    """No node of a lockstep run reads /<v>/odom: a viewer does, and gets what is forged
    there too, but the recording's odometry is the vehicles' own, written from their signed
    statuses (docs/design.md, D40)."""
    reference = inprocess_summary(tmp_path / "inprocess", SHORT)
    launch = Launch([*SHORT, "--clock", "realtime", "--rate", "4"], run_dir)   # 5 s of steps
    domain = launch.wait_for(r"ROS_DOMAIN_ID=(\d+)").group(1)
    viewer = subprocess.Popen([sys.executable, "-m", "cpf_sim.tools.cli", "topic", "echo",
                               "/auv1/odom"], env={**os.environ, "ROS_DOMAIN_ID": domain},
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                              start_new_session=True)
    # the forged odometry waits for its reader, the viewer
    floods = [Flooder(domain, "--topic", "/auv1/odom", "--type", "nav_msgs/msg/Odometry",
                      "--count", "50", "--from-step", "40", "--readers", "1"),
              Flooder(domain, "--topic", "/cpf_evil/chatter", "--type", "std_msgs/msg/String",
                      "--size", str(256 * 1024), "--seconds", "4", "--from-step", "40")]
    try:
        code, err = launch.finish(timeout=240)
        sent = [f.report() for f in floods]
    finally:
        for f in floods:
            f.close()
        stop([viewer])
    assert code == 0, err[-2000:]
    assert sent[0]["sent"] == 50 and sent[0]["readers"] >= 1 and sent[1]["sent"] >= 1, sent
    summary = json.loads((run_dir / "summary.json").read_text())
    assert run_facts(summary) == run_facts(reference)
    assert summary["recording"]["rejected"] == {} and summary["recording"]["complete"]
    counts = open_bag(run_dir / "recording").topic_counts()
    assert "/cpf_evil/chatter" not in counts, sorted(counts)
    assert not [t for t in counts if t.startswith("/cpf/unverified/") and "odom" in t], counts
    # every vehicle's odometry of every other step (10 Hz of sim time), nothing forged
    assert counts["/auv1/odom"] == counts["/auv2/odom"] == len(range(0, 401, 2))
    assert summary["recording"]["messages"] == sum(
        n for t, n in counts.items() if not t.startswith(("/cpf/unverified/", "/cpf/rejected/")))


@pytest.mark.parametrize("topic, type_name", [
    ("/cpf/step", "cpf_msgs/msg/Step"), ("/auv1/path", "nav_msgs/msg/Path"),
    ("/cpf_evil/chatter", "std_msgs/msg/String")], ids=["step", "path", "new-topic"])
def test_a_flood_of_256_kb_messages_leaves_the_recorder_and_recording_bounded(
        run_dir, tmp_path, topic, type_name):
    """8 s at the flooder's full rate (reliable: as fast as the slowest reader takes them)
    during a 12 s run: the run is the in-process run, and the recording holds at most the
    bound of what was refused. The recorder's memory is that of its DDS readers' queues on a
    run topic (printed), and does not grow at all for a topic of no run."""
    args = ["scenarios/paper_auv3.yaml", "--t-final", "12"]
    reference = inprocess_summary(tmp_path / "inprocess", args)
    launch = Launch([*args, "--clock", "realtime", "--rate", "1"], run_dir)
    domain = launch.wait_for(r"ROS_DOMAIN_ID=(\d+)").group(1)
    launch.wait_for(r"t = ")
    rss = PeakRss(pid_of("recorder", run_dir))
    flood = Flooder(domain, "--topic", topic, "--type", type_name,
                    "--size", str(256 * 1024), "--seconds", "8", "--from-step", "20", "--junk",
                    *(["--latched"] if topic == "/auv1/path" else []))
    try:
        while launch.proc.poll() is None:
            rss.poll()
            try:
                launch.proc.wait(timeout=0.1)
            except subprocess.TimeoutExpired:
                pass
        code, err = launch.finish(timeout=60)
        sent = flood.report()
    finally:
        flood.close()
    assert code == 0, err[-2000:]
    summary = json.loads((run_dir / "summary.json").read_text())
    refused_steps = topic == topics.STEP
    assert run_facts(summary, refused_steps) == run_facts(reference, refused_steps)
    size = sum(f.stat().st_size for f in (run_dir / "recording").iterdir())
    print(f"flood {topic}: {sent}; recorder peak RSS {rss.mb:.0f} MB, recording "
          f"{size / 2**20:.1f} MiB")
    assert size < BUDGET + 16 * 2**20, f"{size / 2**20:.0f} MiB recorded under a flood {sent}"
    if topic == "/cpf_evil/chatter":     # no topic of the run: the recorder never reads it
        assert rss.mb < 200, f"the recorder grew to {rss.mb:.0f} MB under a flood {sent}"
    filed = json.loads(open_bag(run_dir / "recording").custom_data["cpf.filed"])
    if topic == "/cpf/step":             # too long for a Step: refused before its tag
        received, stored = filed["malformed"][topic]
        assert received >= 1 and stored <= 100 + received // 1000 + 1, filed
        assert summary["recording"]["rejected"] == {"malformed": received}
    if topic == "/auv1/path":            # stored apart: the run's allowance, then the bound
        received, stored = filed["unverified"][topic]
        assert stored < received, filed


def pid_of_vehicle(name: str, run_dir: Path) -> int:
    for pid in alive(run_dir):
        try:
            cmd = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if b"cpf_sim.ros.vehicle" in cmd and f"vehicle:={name}".encode() in cmd:
            return pid
    pytest.fail(f"no process of vehicle {name} for {run_dir}")


def test_a_run_that_stalls_while_refused_messages_pour_in_names_the_flood(run_dir):
    """A vehicle stopped while junk pours in on another's inbox: the run aborts after its
    timeout, and says how many refused messages arrived on which topic. (A flood on a topic
    the stopped vehicle reads would stop with it: a reliable writer goes as fast as its slowest
    reader.)"""
    # paced (at most 80 s of wall time): the flooder starts well before the run could end,
    # however long its start takes on a busy machine; the abort ends the run early
    launch = Launch(["scenarios/paper_auv3.yaml", "--clock", "realtime", "--rate", "5",
                     "--vehicles-per-process", "1"], run_dir)     # auv1's process alone
    domain = launch.wait_for(r"ROS_DOMAIN_ID=(\d+)").group(1)
    launch.wait_for_step(200)
    flood = Flooder(domain, "--topic", "/auv2/inbox", "--type", "cpf_msgs/msg/Delivery",
                    "--size", "64", "--seconds", "60", "--from-step", "0")
    vehicle = None
    try:
        while not flood.started():
            assert flood.proc.poll() is None, "the flooder ended before its flood"
            time.sleep(0.05)
        vehicle = pid_of_vehicle("auv1", run_dir)
        os.kill(vehicle, signal.SIGSTOP)
        code, err = launch.finish(timeout=180)
    finally:
        if vehicle is not None:
            with contextlib.suppress(ProcessLookupError):      # the launcher killed it
                os.kill(vehicle, signal.SIGCONT)
        flood.close()
    assert code == 1, err[-2000:]
    assert "run failed" in err, err[-2000:]
    assert re.search(r"run aborted: no progress for 10 s while [\d,]+ refused messages/s "
                     r"arrive on /auv2/inbox: no ack for step \d+ .* from auv1", err), \
        err[-2000:]
    assert alive(run_dir) == [], "an orphaned process"
    # the relay said it waits for the stopped vehicle several times over: its own repeats
    filed = json.loads(open_bag(run_dir / "recording").custom_data["cpf.filed"])
    assert filed[REPEAT][topics.RELAY_STATS][0] >= 4, filed
    assert all(topics.RELAY_STATS not in by_topic for kind, by_topic in filed.items()
               if kind != REPEAT), filed
