"""Several vehicles per process (`--vehicles-per-process K`): each vehicle its own node, in its
own namespace, on one loop, reading Step once for all (each checking its own tag); the run is
the in-process run, bit for bit, for every K; a dead process of several vehicles is named by
its vehicles."""
from pathlib import Path

import numpy as np
import pytest
import rclpy
import yaml
from cpf_msgs.msg import Step
from rclpy.parameter import Parameter

from cpf_coordination.auth import KeySet
from cpf_msgs_py import topics
from cpf_msgs_py.signing import Trust
from cpf_sim.inprocess import run_inprocess
from cpf_sim.keys.key_file import write_keys
from cpf_sim.recording.reader import iter_messages
from cpf_sim.results.series import RunSeries
from cpf_sim.ros.vehicle import load_setup
from cpf_sim.scenario.definition import load_scenario
from cpf_sim.scenario.fleet_generator import fleet_scenario
from cpf_vehicle.ros.vehicle_node import VehicleNode
from processes import kill_node_of_a_run, run_launcher, sweep

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "scenarios" / "paper_auv3.yaml"
pytestmark = pytest.mark.ros        # every test here spawns node processes


@pytest.fixture(scope="module")
def fleet9(tmp_path_factory) -> Path:
    """Nine AUVs on a random graph: K = 3 makes three full processes, K = 8 one of eight and
    one of a single vehicle."""
    file = tmp_path_factory.mktemp("fleet") / "fleet_9.yaml"
    file.write_text(yaml.safe_dump(fleet_scenario(9, "random", seed=5), sort_keys=False))
    return file


@pytest.fixture(scope="module")
def reference(fleet9):
    series, _ = run_inprocess(load_scenario(fleet9, t_final=T_FINAL))
    assert len(series.packets) > 0, "the comparison needs transmissions"
    return series


T_FINAL = 4.0


@pytest.mark.parametrize("k", [1, 3, 8])
def test_every_grouping_reproduces_the_inprocess_run(tmp_path, fleet9, reference, k):
    out = tmp_path / "run"
    try:
        r = run_launcher([str(fleet9), "--t-final", str(T_FINAL), "--vehicles-per-process",
                          str(k), "--out", str(out)], timeout=300, cwd=ROOT)
    finally:
        sweep(str(out))
    assert r.returncode == 0, r.stderr
    vehicle_logs = sorted(p.name for p in (out / "logs").iterdir()
                          if p.name.startswith("auv"))
    assert len(vehicle_logs) == -(-9 // k)          # ceil(9 / k) vehicle processes
    distributed = RunSeries.load(out / "series.npz")
    assert distributed.names == reference.names
    assert np.array_equal(distributed.packets, reference.packets)
    for field, array in reference.data.items():
        assert np.array_equal(distributed.data[field], array, equal_nan=True), field
    # each vehicle kept its own topics: its status under its own namespace, every step
    counts = {}
    for topic, *_ in iter_messages(out / "recording"):
        counts[topic] = counts.get(topic, 0) + 1
    steps = load_scenario(fleet9, t_final=T_FINAL).n_steps
    assert all(counts[f"/{n}/status"] == steps for n in reference.names)


def test_a_dead_process_of_several_vehicles_is_named_by_them(tmp_path):
    out = tmp_path / "run"
    try:
        code, err = kill_node_of_a_run(
            ["scenarios/paper_auv3.yaml", "--vehicles-per-process", "2", "--out", str(out)],
            f"cpf_sim.ros.vehicle auv1 auv2 .*{out}", ROOT)
    finally:
        sweep(str(out))
    assert code == 1
    failure = err.split("run failed")[1]
    assert "the process of vehicles auv1, auv2 was killed by SIGKILL" in failure, failure



def test_a_process_reads_step_once_and_each_vehicle_checks_its_own_tag(ros_domain, tmp_path):
    """Two vehicles of one process share one Step reader, and a Step whose tag for auv3 is
    wrong steps auv1 and is refused and counted by auv3."""
    names = ["auv1", "auv2", "auv3"]
    base = KeySet.generate(names)
    keys = write_keys(tmp_path / "keys.json", base)
    context = rclpy.Context()
    rclpy.init(context=context)

    def vehicle(name: str, link=None) -> VehicleNode:
        return VehicleNode(load_setup, link, context=context, namespace=f"/{name}",
                           parameter_overrides=[
                               Parameter("scenario_file", value=str(PAPER)),
                               Parameter("vehicle", value=name),
                               Parameter("keys_file", value=str(keys))])
    try:
        first = vehicle("auv1")
        other = vehicle("auv3", first.link)
        assert first.link.receivers == [first.on_step, other.on_step]
        assert first.count_subscribers(topics.STEP) == 1
        assert first.count_publishers(topics.STATUSES) == 1
        nonce = bytes(16)
        for node in (first, other):
            node.trust.nonce = nonce          # a key file made ahead holds no nonce
        step0 = bytearray(Trust(KeySet(base.base, base.vehicles, nonce), names).seal(
            Step(step=0, t=0.0, vehicles=names, inbox_counts=[0, 0, 0]), topics.STEP))
        step0[16 + 8 * 2] ^= 1                 # auv3's link tag (the third) made wrong
        first.link.on_step(bytes(step0))
        assert first.done == 0                 # auv1 stepped on it
        assert other.done == -1 and other.runtime.logic.rejected["bad_mac"] == 1
    finally:
        rclpy.shutdown(context=context)
