"""`plant: external` with ROS: lockstep runs with plant nodes reproduce the in-process run bit
for bit (the unicycle with odometry noise and odometry that stops mid-run, the AUV); async
runs with plant nodes on their own timers keep the formation and hold the safe command when
odometry stops; their TF is their odometry's pose; and a plant node on a wall-clock timer
follows the cmd_vel a test publishes."""
import json
import math
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
from rclpy.executors import SingleThreadedExecutor
from rclpy.serialization import deserialize_message, serialize_message
from tf2_msgs.msg import TFMessage

from cpf_msgs_py import topics
from cpf_msgs_py.schema import type_description_hash
from cpf_sim.inprocess import run_inprocess
from cpf_sim.recording.info import bag_info
from cpf_sim.recording.reader import decode, open_bag
from cpf_sim.results.series import RunSeries
from cpf_sim.ros.plant import PlantNode, load_plant, tf_message
from cpf_sim.scenario.definition import load_scenario
from cpf_vehicle.frames import TWIST, WRENCH
from cpf_vehicle.plant import Odometry as Record
from cpf_vehicle.ros.odometry import command_msg, command_of_msg, odometry_msg, odometry_of_msg
from processes import run_launcher, stop, sweep
from test_async import check_async_summary
from test_plant import SLOWED, lab_errors

ROOT = Path(__file__).resolve().parents[1]
LAB = "scenarios/unicycle3_lab_external.yaml"
pytestmark = pytest.mark.ros
GUARD_S = 120.0               # fails a test that hangs; nothing is timed
# tf2_msgs/msg/TFMessage's RIHS01 hash in ROS 2 Jazzy (ros2/geometry2), as a Jazzy graph
# reports it (`ros2 topic info -v /tf`; rmw_zenoh's key expressions carry it)
TF_MESSAGE_HASH = "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087"


@pytest.fixture
def run_dir(tmp_path):
    out = tmp_path / "run"
    yield out
    sweep(str(out))


UNICYCLE = [*(f"agents.{i}.plant.noise.{k}=0.01" for i in range(3)
              for k in ("position", "orientation", "linear")),
            "agents.1.plant.odom_until=2.0", "agents.2.plant.odom_rate=10"]
AUV = [f"agents.{i}.plant=external" for i in range(3)]


@pytest.mark.parametrize("scenario, t_final, sets", [
    (LAB, 4.0, UNICYCLE), ("scenarios/paper_auv3.yaml", 4.0, AUV)], ids=["unicycle", "auv"])
def test_lockstep_with_plant_nodes_reproduces_inprocess(run_dir, scenario, t_final, sets):
    result = run_launcher([scenario, "--mode", "distributed", "--t-final", str(t_final),
                           "--out", str(run_dir), *(a for s in sets for a in ("--set", s))],
                          timeout=300, cwd=ROOT)
    assert result.returncode == 0, result.stderr
    distributed = RunSeries.load(run_dir / "series.npz")
    reference, _ = run_inprocess(load_scenario(ROOT / scenario, sets, t_final=t_final))
    assert np.array_equal(distributed.packets, reference.packets)
    for field, array in reference.data.items():             # bit for bit, every field
        assert np.array_equal(distributed.data[field], array, equal_nan=True), field
    stale = json.loads((run_dir / "summary.json").read_text())["vehicles"]
    counted = {n: v["odom_stale_steps"] for n, v in stale.items()}
    if scenario == LAB:      # robot2: last odometry at 1.95 s, stale from 2.25 s (max_age 0.25)
        assert counted == {"robot1": 0, "robot2": 36, "robot3": 0}
        assert_tf_is_the_odometry(run_dir, ["robot1", "robot2", "robot3"])
        assert "stale odometry held the safe command at robot2 36 steps" in result.stderr
        replay = subprocess.run([str(ROOT / "scripts" / "cpf"), "bag", "replay", str(run_dir),
                                 "--vehicle", "robot1"], capture_output=True, text=True,
                                cwd=ROOT, timeout=120)
        assert replay.returncode == 2 and "cannot be replayed" in replay.stderr, replay.stderr
    else:
        assert set(counted.values()) == {0}


def assert_tf_is_the_odometry(run_dir, names):
    """The recording's /tf holds one transform per odometry message the plants published
    (noisy, every 2nd step for robot3, none after 2 s for robot2), each with that message's
    stamp, frames and pose, and none twice."""
    odometry = {}
    for _, type_name, _, data in open_bag(run_dir).messages(
            {f"{topics.UNVERIFIED}{topics.odom_topic(v)}" for v in names}):
        m = decode(type_name, data)         # (that of t_0 is repeated until the run steps)
        odometry[(m.child_frame_id, m.header.stamp.sec, m.header.stamp.nanosec)] = m
    transforms = [t for _, type_name, _, data in open_bag(run_dir).messages(
        {topics.UNVERIFIED + topics.TF}) for t in decode(type_name, data).transforms]
    keys = [(t.child_frame_id, t.header.stamp.sec, t.header.stamp.nanosec) for t in transforms]
    assert len(keys) == len(set(keys)) and set(keys) == set(odometry)
    for key, t in zip(keys, transforms, strict=True):
        pose = odometry[key].pose.pose
        assert t.header.frame_id == "odom"
        assert (t.transform.translation.x, t.transform.translation.y,
                t.transform.translation.z) == (pose.position.x, pose.position.y,
                                               pose.position.z)
        assert t.transform.rotation == pose.orientation
    tf = bag_info(run_dir / "recording").topic(topics.UNVERIFIED + topics.TF)
    # (the writers matched when the first transform came: one or more of the plants)
    assert {(q["reliability"], q["durability"]) for q in tf.offered_qos_profiles} == \
        {("reliable", "volatile")}


def async_lab(run_dir, t_final: float, *sets: str):
    result = run_launcher([LAB, "--mode", "distributed", "--clock", "async", "--rate", "5",
                           "--t-final", f"{t_final:g}", "--out", str(run_dir),
                           *(a for s in sets for a in ("--set", s))], timeout=600, cwd=ROOT)
    assert result.returncode == 0, result.stderr[-4000:]
    summary = json.loads((run_dir / "summary.json").read_text())
    kept_up = check_async_summary(summary, result, round(t_final / 0.05) + 1)
    return result, summary, RunSeries.load(run_dir / "series.npz"), kept_up


ASYNC_WINDOW = (20.0, 30.0)      # 5 to 15 s after robot1's slow-down ([5, 15) s)


def test_an_async_run_drives_plant_nodes_on_their_own_timers(run_dir):
    """The lab at 5x for 30 s of /clock, each robot's plant node on its own timer: every step
    recorded; the formation kept as in-process (0.36 in gamma, 0.9 mm of PF error in the
    window; 0.36 and 0.8 mm at --rate 1), within bounds that fail without the controllers
    (no odometry: 0.24 m; a coordination gain of 0.001: 4.9) whenever the machine kept its
    deadlines (the last line says when it did not: check_async_summary)."""
    result, summary, series, kept_up = async_lab(run_dir, 30.0, *SLOWED)
    coordination, pf = lab_errors(series, ASYNC_WINDOW)
    blind = [f"agents.{i}.plant.odom_until=0" for i in range(3)]
    without_pf, _ = run_inprocess(load_scenario(ROOT / LAB, [*SLOWED, *blind], t_final=30.0))
    without, _ = run_inprocess(load_scenario(ROOT / LAB, [*SLOWED, "coordination.k=0.001"],
                                             t_final=30.0))
    assert lab_errors(without_pf, ASYNC_WINDOW)[1] > 0.05
    assert lab_errors(without, ASYNC_WINDOW)[0] > 1.0
    if kept_up:
        assert coordination < 1.0 and pf < 0.05, (coordination, pf)
        assert {n: v["odom_stale_steps"] for n, v in summary["vehicles"].items()} == {
            "robot1": 0, "robot2": 0, "robot3": 0}


def test_odometry_that_stops_in_an_async_run_holds_the_safe_command(run_dir):
    """robot2's plant stops publishing odometry 8 s into its run: robot2's steps from then on
    are stale, counted, on the safe command (gamma waits, the neighbours are told gamma_dot =
    0), and the last line says how many. When the machine kept its deadlines, the first stale
    step is max_age (in ROS time) after the last odometry and no other step is stale; a busy
    one makes late steps find their odometry stale too, which is counted the same way."""
    until, max_age, t_final = 8.0, 0.25, 15.0
    result, summary, series, kept_up = async_lab(run_dir, t_final,
                                                 f"agents.1.plant.odom_until={until}")
    stale = np.diff(series.data["odom_stale"][:, 1], prepend=0) == 1
    counted = int(series.data["odom_stale"][-1, 1])
    assert summary["vehicles"]["robot2"]["odom_stale_steps"] == counted == stale.sum()
    # "at robot2 N steps", or "at robot2 N, robot3 M steps" when late steps found others stale
    assert re.search(rf"stale odometry held the safe command at [^;]*\brobot2 {counted}(,| steps)",
                     result.stderr), result.stderr[-2000:]
    fresh = np.nonzero(~stale)[0]
    first = fresh[-1] + 1 if fresh.size else 0      # from here on, every step is stale
    assert first < len(stale)                       # the last steps are: no odometry came back
    gamma = series.data["gamma"][first:, 1]
    assert np.all(gamma == gamma[0]) and np.all(series.data["gamma_dot"][first:, 1] == 0.0)
    if kept_up:
        # the last odometry was of plant time until - dt, the plant started at robot2's step 0
        assert until - 0.05 + max_age - 1e-6 <= series.t[first] <= until + max_age + 1.0
        assert not stale[:first].any() and summary["vehicles"]["robot1"]["odom_stale_steps"] == 0


def test_a_plant_node_on_the_wall_clock_follows_cmd_vel(ros_domain):
    """The plant's timer holds the latest command: between two odometry messages that both
    report v = 0.1 and no turn, robot1 has moved v (k_j - k_i) dt along its heading."""
    scenario = load_scenario(ROOT / LAB)
    context = rclpy.Context()
    rclpy.init(context=context)
    plant = tester = executor = None
    try:
        plant = PlantNode(load_plant(scenario, "robot1"), "robot1", timer=True,
                          context=context, namespace="/robot1")
        tester = rclpy.create_node("tester", context=context)
        odoms = []
        qos = topics.lockstep_qos()
        tester.create_subscription(Odometry, "/robot1/odom", odoms.append, qos)
        command = tester.create_publisher(Twist, "/robot1/cmd_vel", qos)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(plant)
        executor.add_node(tester)
        deadline = time.monotonic() + GUARD_S
        moving = []
        while len(moving) < 20:
            assert time.monotonic() < deadline, f"{len(odoms)} odometry messages only"
            twist = Twist()
            twist.linear.x = 0.1
            command.publish(twist)
            executor.spin_once(timeout_sec=0.01)
            moving = [m for m in odoms if m.twist.twist.linear.x == 0.1]
    finally:
        if executor is not None:
            executor.shutdown()
        for node in (plant, tester):
            if node is not None:
                node.destroy_node()    # else their endpoints outlive the test on its domain
        rclpy.shutdown(context=context)
    first, last = moving[0], moving[-1]
    k = [round((m.header.stamp.sec + m.header.stamp.nanosec * 1e-9) / scenario.dt)
         for m in (first, last)]
    p0, p1 = first.pose.pose.position, last.pose.pose.position
    assert math.hypot(p1.x - p0.x, p1.y - p0.y) == pytest.approx(0.1 * (k[1] - k[0])
                                                                 * scenario.dt, abs=1e-9)
    assert math.atan2(p1.y - p0.y, p1.x - p0.x) == pytest.approx(0.3, abs=1e-9)  # its heading
    assert first.header.frame_id == "odom" and first.child_frame_id == "robot1/base_link"


def run_robot1_remote_with_a_plant(tmp_path, ros_domain, t_final: float, clock: list[str],
                                   plant_params: list[str]):
    """The lab with robot1 joined by `run_vehicle.sh --plant external [clock]` and its plant
    a process of its own (`python -m cpf_sim.ros.plant -p ...plant_params`): every process
    exits 0 and is gone afterwards. Returns the run folder."""
    run_dir, domain = tmp_path / "run", ros_domain.domain_id
    keys = tmp_path / "fleet"
    subprocess.run([str(ROOT / "scripts" / "cpf"), "keys", "create", str(keys), "--scenario",
                    LAB], cwd=ROOT, check=True, capture_output=True)
    ros_domain.release()                 # the run holds it now (--domain-id)
    env = {**os.environ, "ROS_DOMAIN_ID": str(domain)}
    vehicle = subprocess.Popen(
        [str(ROOT / "scripts" / "run_vehicle.sh"), LAB, "robot1", "--domain-id", str(domain),
         "--keys", str(keys / "robot1.keys"), "--t-final", str(t_final), "--plant", "external",
         *clock], cwd=ROOT, env=env, stderr=subprocess.PIPE, text=True, start_new_session=True)
    plant = subprocess.Popen(
        [sys.executable, "-m", "cpf_sim.ros.plant", "--ros-args", "-r", "__ns:=/robot1",
         "-p", "vehicle:=robot1", "-p", f"scenario_file:={ROOT / LAB}",
         *(a for param in plant_params for a in ("-p", param))],
        cwd=ROOT, env=env, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        result = run_launcher([LAB, "--mode", "distributed", "--remote", "robot1", "--keys",
                               str(keys / "base.keys"), "--domain-id", str(domain),
                               "--t-final", str(t_final), "--out", str(run_dir), *clock],
                              timeout=300, cwd=ROOT)
        if result.returncode != 0:
            stop([vehicle, plant])
        assert result.returncode == 0, (result.stderr[-3000:], vehicle.stderr.read()[-3000:],
                                        plant.stderr.read()[-3000:])
        assert vehicle.wait(timeout=120) == 0, vehicle.stderr.read()[-2000:]
        assert plant.wait(timeout=120) == 0, plant.stderr.read()[-2000:]
    finally:
        stop([vehicle, plant])
    return run_dir


def test_a_vehicle_of_its_own_host_drives_a_plant_process_over_the_topics(tmp_path,
                                                                          ros_domain):
    """robot1 joins from `run_vehicle.sh --plant external` and its plant is a process of its
    own (the stand-in for a simulator: `python -m cpf_sim.ros.plant`); the run is still the
    in-process run, bit for bit, and the plant ends with it."""
    t_final = 3.0
    run_dir = run_robot1_remote_with_a_plant(tmp_path, ros_domain, t_final, [],
                                             [f"t_final:={t_final}"])
    distributed = RunSeries.load(run_dir / "series.npz")
    reference, _ = run_inprocess(load_scenario(ROOT / LAB, t_final=t_final))
    for field, array in reference.data.items():
        assert np.array_equal(distributed.data[field], array, equal_nan=True), field


def test_a_remote_vehicle_drives_a_plant_process_on_the_wall_clock(tmp_path, ros_domain):
    """docs/own-vehicle.md's commands: robot1 joins with `run_vehicle.sh --plant external
    --clock async --time wall` and drives a plant process on its own timer (`-p timer:=true`)
    over the standard topics; every step is recorded, robot1 follows its path (its PF error falls),
    and the plant ends once its vehicle is gone."""
    run_dir = run_robot1_remote_with_a_plant(tmp_path, ros_domain, 10.0,
                                             ["--clock", "async", "--time", "wall"],
                                             ["timer:=true"])
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["steps"] == 201 and summary["recording"]["complete"]
    assert summary["vehicles"]["robot1"]["timing"]["steps"] == 201
    pf = RunSeries.load(run_dir / "series.npz").data["pf_error"][:, 0]
    assert pf[-1] < 0.5 * pf[0], (pf[0], pf[-1])


# -- the messages (no process) ----------------------------------------------------------------
def test_odometry_and_commands_cross_the_messages_exactly_and_others_are_refused():
    dt = 0.05
    q = (math.cos(0.4), 0.0, math.sin(0.4) * 0.6, math.sin(0.4) * 0.8)
    odom = Record(37, (1.0 / 3, -2.5, 0.1), q, (0.2, 1e-9, 0.0), (0.0, -0.1, 0.7))
    m = odometry_msg(odom, "auv2", dt)
    assert odometry_of_msg(m, "auv2", dt) == odom             # every float, and the step
    assert odometry_of_msg(m, "auv1", dt) is None             # another vehicle's frames
    m.header.frame_id = "world"
    assert odometry_of_msg(m, "auv2", dt) is None             # not REP 105's odom
    m = odometry_msg(odom, "auv2", dt)
    m.header.stamp.nanosec += 1000
    assert odometry_of_msg(m, "auv2", dt) is None             # not stamped on a step
    m = odometry_msg(odom, "auv2", dt)
    m.pose.pose.orientation.w = 2.0
    assert odometry_of_msg(m, "auv2", dt) is None             # not a rotation
    for kind, command in ((TWIST, (0.21, -1.5)), (WRENCH, (120.0, -3.25, 7.0))):
        assert command_of_msg(kind, command_msg(kind, command, "v", 1.0)) == command
    sideways = command_msg(TWIST, (0.1, 0.0), "v", 0.0)
    sideways.linear.y = 0.05
    assert command_of_msg(TWIST, sideways) is None
    wrench = command_msg(WRENCH, (1.0, 0.0, 0.0), "auv1", 0.5)
    assert wrench.header.frame_id == "auv1/base_link"
    assert (wrench.wrench.force.x, wrench.wrench.torque.y) == (1.0, 0.0)


def test_tf_messages_are_upstreams_and_carry_the_odometry_pose():
    """The TFMessage setup.sh builds is ros2/geometry2's (its type hash), round-trips, and the
    plant's transform is its odometry's stamp, frames and pose."""
    assert type_description_hash(topics.TF_TYPE) == TF_MESSAGE_HASH
    q = (math.cos(0.3), 0.1, -0.2, math.sqrt(1 - math.cos(0.3) ** 2 - 0.05))
    m = odometry_msg(Record(41, (1.0 / 3, -2.5, 0.125), q, (0.2, 0.0, 0.0), (0.0, 0.0, 0.7)),
                     "robot2", 0.05)
    tf = tf_message(m)
    assert deserialize_message(serialize_message(tf), TFMessage) == tf
    (t,) = tf.transforms
    assert (t.header, t.child_frame_id) == (m.header, "robot2/base_link")
    assert t.header.frame_id == "odom" and (t.header.stamp.sec, t.header.stamp.nanosec) == \
        (2, 50_000_000)
    assert (t.transform.translation.x, t.transform.translation.y,
            t.transform.translation.z) == (1.0 / 3, -2.5, 0.125)
    assert t.transform.rotation == m.pose.pose.orientation
    qos = topics.tf_qos()          # as tf2_ros's TransformBroadcaster
    assert (qos.reliability.name, qos.history.name, qos.depth, qos.durability.name) == \
        ("RELIABLE", "KEEP_LAST", 100, "VOLATILE")


def test_a_late_vehicle_still_gets_the_first_odometry(ros_domain):
    """A stray reader of /robot1/odom (a viewer) matched first makes the plant publish the
    odometry of t_0 before the vehicle's reader exists: it repeats it until the first
    command, so the late reader gets it, the same message every time."""
    scenario = load_scenario(ROOT / LAB)
    context = rclpy.Context()
    rclpy.init(context=context)
    nodes, executor = [], SingleThreadedExecutor(context=context)
    try:
        nodes.append(PlantNode(load_plant(scenario, "robot1"), "robot1", context=context,
                               namespace="/robot1"))
        stray, late = [], []
        nodes.append(rclpy.create_node("stray", context=context))
        nodes[-1].create_subscription(Odometry, "/robot1/odom", stray.append,
                                      topics.lockstep_qos())
        for node in nodes:
            executor.add_node(node)
        deadline = time.monotonic() + GUARD_S
        while not stray:
            assert time.monotonic() < deadline, "no first odometry"
            executor.spin_once(timeout_sec=0.05)
        nodes.append(rclpy.create_node("late", context=context))
        nodes[-1].create_subscription(Odometry, "/robot1/odom", late.append,
                                      topics.lockstep_qos())
        executor.add_node(nodes[-1])
        while not late:
            assert time.monotonic() < deadline, "the late reader never got the first odometry"
            executor.spin_once(timeout_sec=0.05)
    finally:
        executor.shutdown()
        for node in nodes:
            node.destroy_node()
        rclpy.shutdown(context=context)
    assert late[0] == stray[0] and late[0].header.stamp.sec == late[0].header.stamp.nanosec == 0
