"""No viewer holds a run back: the QoS a vehicle's topics are offered with, the QoS `cpf topic`
reads them with, and a lockstep run with a stopped `cpf topic echo` on /auv1/odom and on
/auv1/status that ends as the run without a viewer does.

Waits are bounded by progress (a message, a graph entry, the run's end), with guards against
a hang that are never assertions on speed.
"""
import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import rclpy
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, ReliabilityPolicy

from cpf_coordination.auth import KeySet
from cpf_msgs_py import topics
from cpf_sim.inprocess import run_inprocess
from cpf_sim.keys.key_file import write_keys
from cpf_sim.launch.hosts import PROFILE_VARIABLES
from cpf_sim.recording.info import bag_info
from cpf_sim.results.run_folder import write_run_folder
from cpf_sim.results.series import RunSeries
from cpf_sim.ros.vehicle import load_setup
from cpf_sim.scenario.definition import load_scenario
from cpf_sim.tools.topic.api import choose_qos
from cpf_vehicle.ros.vehicle_node import VehicleNode
from processes import RUN_SCENARIO, stop, sweep

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "scenarios" / "paper_auv3.yaml"
GUARD_S = 120          # against a hang, never an assertion on speed
pytestmark = pytest.mark.ros

R, BE = ReliabilityPolicy.RELIABLE, ReliabilityPolicy.BEST_EFFORT
VOL, TL = DurabilityPolicy.VOLATILE, DurabilityPolicy.TRANSIENT_LOCAL
ALL, LAST = HistoryPolicy.KEEP_ALL, HistoryPolicy.KEEP_LAST
# topic: (reliability, durability) as the graph reports them; (history, depth) as created
# (DDS discovery does not carry the history: the graph reports UNKNOWN, depth 0)
OFFERED = {
    "/auv1/packets": ((R, VOL), (ALL, None)),
    "/auv1/status": ((R, VOL), (LAST, topics.VIEWER_DEPTH)),
    topics.STATUSES: ((R, VOL), (ALL, None)),
    "/auv1/odom": ((R, VOL), (LAST, topics.VIEWER_DEPTH)),
    "/auv1/path": ((R, TL), (LAST, 1)),
}


@pytest.fixture
def vehicle_and_observer(ros_domain, tmp_path):
    """auv1's vehicle node of the paper scenario and an observer node, in one context."""
    keys = write_keys(tmp_path / "keys.json", KeySet.generate(["auv1", "auv2", "auv3"]))
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = VehicleNode(load_setup, context=context, namespace="/auv1", parameter_overrides=[
            Parameter("scenario_file", value=str(PAPER)), Parameter("vehicle", value="auv1"),
            Parameter("keys_file", value=str(keys))])
        observer = rclpy.create_node("observer", context=context)
        yield node, observer
    finally:
        rclpy.shutdown(context=context)


def test_vehicle_topics_are_offered_with_lockstep_viewer_and_latched_qos(vehicle_and_observer):
    node, observer = vehicle_and_observer
    deadline = time.monotonic() + GUARD_S
    while not all(observer.get_publishers_info_by_topic(t) for t in OFFERED):
        assert time.monotonic() < deadline, "the vehicle's publishers never appeared"
        time.sleep(0.1)
    publishers = {p.topic_name: p for p in (node.packets_pub, node.status_pub,
                                            node.link.status_pub, node.odom_pub,
                                            node.path_pub)}
    for topic, ((reliability, durability), (history, depth)) in OFFERED.items():
        (info,) = observer.get_publishers_info_by_topic(topic)
        assert (info.qos_profile.reliability, info.qos_profile.durability) == \
            (reliability, durability), topic
        created = publishers[topic].qos_profile
        assert created.history == history and depth in (None, created.depth), topic


def test_topic_tools_read_volatile_topics_best_effort_and_latched_ones_reliable(
        vehicle_and_observer):
    """A best-effort reader cannot hold a reliable writer back; --qos-reliability overrides."""
    _, observer = vehicle_and_observer
    deadline = time.monotonic() + GUARD_S
    while not all(observer.get_publishers_info_by_topic(t) for t in OFFERED):
        assert time.monotonic() < deadline, "the vehicle's publishers never appeared"
        time.sleep(0.1)
    chosen = {t: choose_qos(node=observer, topic=t) for t in OFFERED}
    assert {t: (q.reliability, q.durability) for t, q in chosen.items()} == {
        "/auv1/packets": (BE, VOL), "/auv1/status": (BE, VOL), topics.STATUSES: (BE, VOL),
        "/auv1/odom": (BE, VOL), "/auv1/path": (R, TL)}

    flags = SimpleNamespace(qos_profile=None, qos_reliability="reliable", qos_durability=None,
                            qos_depth=None, qos_history=None)
    assert choose_qos(node=observer, topic=topics.STATUSES, args=flags).reliability == R


# -- a run with stalled viewers ---------------------------------------------------------------
# more steps than a KEEP_ALL writer's history holds (Fast DDS's default max_samples, 5000): a
# reliable reader that never acks makes the writer's 5001st publish fail, and with it the run
T_FINAL = 260.0


class StalledEchoes:
    """`cpf topic echo TOPIC` per topic on a run's domain, each SIGSTOPped once it printed its
    first message, kept stopped until `close` (SIGCONT, then stopped and reaped). Their
    participant's lease is an hour, so that the run keeps them as readers while they are
    stopped (with Fast DDS's default, 20 s, it drops them)."""

    def __init__(self, topics_: list[str], profile: Path, domain: str):
        env = {**os.environ, "ROS_DOMAIN_ID": domain}
        env.update({var: str(profile) for var in PROFILE_VARIABLES})
        self.procs = [subprocess.Popen([sys.executable, "-m", "cpf_sim.tools.cli", "topic",
                                        "echo", t], env=env, text=True, stdout=subprocess.PIPE,
                                       stderr=subprocess.DEVNULL, start_new_session=True)
                      for t in topics_]
        self.stopped = [threading.Event() for _ in self.procs]
        for p, stopped in zip(self.procs, self.stopped, strict=True):
            threading.Thread(target=self._stop_after_first_line, args=(p, stopped),
                             daemon=True).start()

    @staticmethod
    def _stop_after_first_line(p, stopped):
        if p.stdout.readline():
            os.kill(p.pid, signal.SIGSTOP)
            stopped.set()
        for _ in p.stdout:           # what it prints once continued
            pass

    def still_stopped(self) -> bool:
        return all(p.poll() is None and Path(f"/proc/{p.pid}/stat").read_text().split(") ")[1]
                   .startswith("T") for p in self.procs)

    def close(self):
        for p in self.procs:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGCONT)
        stop(self.procs)


def long_lease_profile(loopback: Path, path: Path) -> Path:
    lease = "<discovery_config><leaseDuration><sec>3600</sec></leaseDuration></discovery_config>"
    path.write_text(loopback.read_text().replace("<builtin>", "<builtin>" + lease, 1))
    return path


def test_a_run_with_stopped_echoes_on_odom_and_status_ends_as_without(loopback_only, tmp_path):
    run_dir = tmp_path / "run"
    profile = long_lease_profile(loopback_only, tmp_path / "long-lease.xml")
    proc = subprocess.Popen([*RUN_SCENARIO, str(PAPER),
                             "--mode", "distributed", "--t-final", str(T_FINAL),
                             "--out", str(run_dir)], cwd=ROOT, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            start_new_session=True)
    echoes, err = None, []
    try:
        for line in proc.stderr:                    # the launcher's first lines name the domain
            err.append(line)
            match = re.search(r"ROS_DOMAIN_ID=(\d+)", line)
            if match:
                echoes = StalledEchoes(["/auv1/odom", "/auv1/status"], profile, match.group(1))
                break
        assert echoes is not None, "".join(err)
        for stopped in echoes.stopped:
            assert stopped.wait(GUARD_S), "an echo printed nothing"
        rest = threading.Thread(target=lambda: err.extend(proc.stderr), daemon=True)
        rest.start()
        rc = proc.wait(timeout=10 * GUARD_S)
        rest.join(GUARD_S)
        assert echoes.still_stopped()               # stalled for the whole run
    finally:
        if echoes is not None:
            echoes.close()
        stop([proc])
        sweep(str(run_dir))
    assert rc == 0, "".join(err)[-4000:]
    scenario = load_scenario(PAPER, t_final=T_FINAL)
    reference, wall = run_inprocess(scenario)
    distributed = RunSeries.load(run_dir / "series.npz")
    assert np.array_equal(distributed.packets, reference.packets)
    for field, array in reference.data.items():
        assert np.array_equal(distributed.data[field], array, equal_nan=True), field
    without = write_run_folder(tmp_path / "inprocess", scenario, reference, wall,
                               figures=False)
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["recording"]["complete"] and summary["recording"]["end"] == "DONE"
    apart = {"mode", "wall_s", "rtf", "recording"}      # how the run ran, not what it computed
    assert {k: v for k, v in summary.items() if k not in apart} == \
        json.loads(json.dumps({k: v for k, v in without.items() if k not in apart}))
    # the recording holds the vehicle's odometry, written from its signed status (the
    # recorder reads no /<v>/odom of a lockstep run: D40), under the QoS the vehicle offers
    odom = bag_info(run_dir / "recording").topic("/auv1/odom")
    assert odom.count == len(range(0, scenario.n_steps, 2))      # odom_period 0.1 s, 2 steps
    assert [(q["reliability"], q["durability"]) for q in odom.offered_qos_profiles] == \
        [("reliable", "volatile")]


def test_the_live_views_reader_cannot_hold_a_writer_back():
    """The viewer node (cpf_sim.ros.viewer) reads volatile topics best effort, KEEP_LAST; the
    latched facts reliable and transient-local, from KEEP_LAST writers."""
    volatile, latched = topics.watching_qos(latched=False), topics.watching_qos(latched=True)
    assert (volatile.reliability, volatile.durability, volatile.history, volatile.depth) == \
        (BE, VOL, LAST, topics.WATCH_DEPTH)
    assert (latched.reliability, latched.durability, latched.history) == (R, TL, LAST)
