"""cpf_msgs and its Python helpers (cpf_msgs_py): conversions, schema, YAML/CSV output."""
from __future__ import annotations

import io
import json
import math
import struct
import subprocess
import sys
import textwrap
from dataclasses import asdict

import numpy as np
import pytest
from cpf_msgs.msg import Ack, CoordinationPacket, Delivery, RelayStats, RunControl, Scenario, Step  # noqa: E402  # noqa: E402
from cpf_msgs.msg import VehicleStatus as VehicleStatusMsg  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402

from cpf_coordination.packets import BROADCAST, Kind, Packet
from cpf_msgs_py import convert, topics  # noqa: E402
from cpf_msgs_py.schema import (  # noqa: E402
    DELIMITER,
    MessageDefinitionNotFound,
    find_msg_file,
    ros2msg_schema,
    type_description_hash,
)
from cpf_msgs_py.status_batch import batch_pieces, batch_statuses, batch_to_cdr
from cpf_msgs_py.status_cdr import (  # noqa: E402
    odometry_to_cdr,
    path_to_cdr,
    status_from_cdr,
    status_head,
    status_odometry_cdr,
    status_to_cdr,
)
from cpf_msgs_py.step_cdr import StepReader  # noqa: E402
from cpf_msgs_py.yaml_dump import (  # noqa: E402
    MessageTypeError,
    get_message_class,
    message_to_csv,
    message_to_ordereddict,
    message_to_yaml,
)
from cpf_vehicle.status import VehicleStatus


def bits(x: float) -> bytes:
    """Exact identity of a float, sign of zero included."""
    return struct.pack("<d", x)


# --- fixtures -----------------------------------------------------------------------------------

DT = 0.05


def make_packet(step: int = 3, kind: Kind = Kind.DATA) -> Packet:
    return Packet(stamp=step * DT, sender=2, receiver=BROADCAST if kind == Kind.DATA else 1,
                  sequence=17, kind=kind, gamma=0.1 + 0.2, gamma_dot=1.0 / 3.0, v_r=1.0,
                  v_tilde=-0.0, omega_bar=-5e-324, echoed_delay=0.123456789012345678,
                  data_stamp=2 * DT)


def make_status(step: int = 3) -> VehicleStatus:
    return VehicleStatus(
        step=step, t=step * DT, vehicle=1,
        gamma=0.1 + 0.2, gamma_dot=1.0 / 3.0, v_tilde=-1e-17, omega_bar=-0.0,
        position=np.array([10.0, -15.000000000000002, -5.0]),
        desired=np.array([math.pi, math.e, 1e300]),
        orientation=np.array([0.9238795325112867, 0.0, 0.0, 0.3826834323650898]),
        linear_velocity=np.array([1.25, -0.5, 7e-9]),
        angular_velocity=np.array([0.0, 0.01, -0.02]),
        pf_error=1.0000000000000002, tracking_error=0.7071067811865476,
        lyapunov=12.5, trigger_index=0.999999999, estimate_error=0.49999999,
        estimate_bound=0.5, threshold=0.5, estimate_assumption=1, neighbours=(2, 3),
        estimates=(0.30000000000000004, -2.5e-8), estimate_sequences=(7, 2**63),
        link_bounds=(0.5625, math.inf), link_sequences=(7, 0), link_assumptions=(0, 2),
        tx=2**64 - 1, echoes=4, rx=123456789, rx_rejected=0, saturated=True)


def assert_status_equal(a: VehicleStatus, b: VehicleStatus) -> None:
    for name in ("step", "vehicle", "neighbours", "tx", "echoes", "rx", "rx_rejected",
                 "saturated"):
        assert getattr(a, name) == getattr(b, name), name
        assert type(getattr(a, name)) is type(getattr(b, name)), name
    for name in ("t", "gamma", "gamma_dot", "v_tilde", "omega_bar", "pf_error",
                 "tracking_error", "lyapunov", "trigger_index", "estimate_error",
                 "estimate_bound", "threshold"):
        assert bits(getattr(a, name)) == bits(getattr(b, name)), name
    for name in ("position", "desired", "orientation", "linear_velocity", "angular_velocity"):
        va, vb = getattr(a, name), getattr(b, name)
        assert isinstance(vb, np.ndarray) and vb.dtype == np.float64 and vb.shape == va.shape
        assert va.tobytes() == vb.tobytes(), name
    assert [bits(e) for e in a.estimates] == [bits(e) for e in b.estimates]
    assert [bits(e) for e in a.link_bounds] == [bits(e) for e in b.link_bounds]
    for name in ("offset_estimates", "offset_bounds"):
        assert [bits(e) for e in getattr(a, name)] == [bits(e) for e in getattr(b, name)], name
    assert a.estimate_sequences == b.estimate_sequences
    assert a.link_sequences == b.link_sequences
    assert a.link_assumptions == b.link_assumptions
    assert a.estimate_assumption == b.estimate_assumption
    assert isinstance(b.estimates, tuple) and isinstance(b.neighbours, tuple)


# --- time --------------------------------------------------------------------------------------

def test_time_msg_rounds_to_nearest_ns():
    t = convert.time_msg(3 * DT)                       # 0.15000000000000002
    assert (t.sec, t.nanosec) == (0, 150_000_000)
    t = convert.time_msg(1.9999999999)                 # rounds up into the next second
    assert (t.sec, t.nanosec) == (2, 0)
    t = convert.time_msg(-1.7)
    assert (t.sec, t.nanosec) == (-2, 300_000_000)
    t = convert.time_msg(399.95)
    assert (t.sec, t.nanosec) == (399, 950_000_000)
    assert convert.time_float(convert.time_msg(12.345678901)) == 12.345678901
    with pytest.raises(ValueError):
        convert.time_msg(float("nan"))


@pytest.mark.parametrize("t", [0.0, 3 * DT, 1.9999999999, -1.7, 399.95, 1e6 + 0.123456789])
def test_clock_cdr_is_the_serialized_clock_message(t):
    """The /clock bytes the clock publishes are those of the Clock message of time_msg(t)."""
    from rosgraph_msgs.msg import Clock

    assert convert.clock_cdr(t) == serialize_message(Clock(clock=convert.time_msg(t)))
    with pytest.raises(ValueError):
        convert.clock_cdr(float("inf"))


# --- CoordinationPacket ------------------------------------------------------------------------

def test_packet_round_trip_is_exact_and_stamp_comes_from_step():
    p = make_packet(step=3)
    assert p.stamp == 0.15000000000000002
    m = convert.packet_to_msg(p, step=3, frame_id="auv2")
    assert isinstance(m, CoordinationPacket)
    assert (m.header.stamp.sec, m.header.stamp.nanosec) == (0, 150_000_000)
    assert m.header.frame_id == "auv2"
    assert (m.step, m.sender, m.receiver, m.sequence, m.kind) == (3, 2, -1, 17, 0)
    assert m.receiver == CoordinationPacket.BROADCAST
    # the ns-rounded header stamp does NOT give the simulation's float back ...
    assert convert.time_float(m.header.stamp) == 0.15
    assert convert.time_float(m.header.stamp) != p.stamp
    # ... the step does, through the wire format too
    m2 = deserialize_message(serialize_message(m), CoordinationPacket)
    q = convert.msg_to_packet(m2, DT)
    assert q == p
    assert bits(q.stamp) == bits(p.stamp)
    for name in ("gamma", "gamma_dot", "v_r", "v_tilde", "omega_bar", "echoed_delay",
                 "data_stamp"):
        assert bits(getattr(q, name)) == bits(getattr(p, name)), name
    assert q.kind is Kind.DATA and isinstance(q.kind, Kind)


def test_echo_packet_round_trip():
    p = make_packet(step=8001, kind=Kind.ECHO)
    m = deserialize_message(serialize_message(convert.packet_to_msg(p, 8001)),
                            CoordinationPacket)
    assert m.kind == CoordinationPacket.ECHO == 1
    q = convert.msg_to_packet(m, DT)
    assert q == p and q.kind is Kind.ECHO and q.receiver == 1
    assert q.stamp == 8001 * DT


@pytest.mark.parametrize("dt", [0.05, 0.01, 0.1, 1.0 / 3.0])
def test_packet_stamp_reconstruction_over_a_run(dt):
    mismatches_from_header = 0
    for k in range(0, 8001, 7):
        p = Packet(stamp=k * dt, sender=0, receiver=1, sequence=k, kind=Kind.DATA)
        m = convert.packet_to_msg(p, k)
        assert convert.msg_to_packet(m, dt).stamp == p.stamp
        mismatches_from_header += convert.time_float(m.header.stamp) != p.stamp
    # the header stamp alone would have broken exactness somewhere
    assert mismatches_from_header > 0


# --- VehicleStatus -----------------------------------------------------------------------------

def test_status_round_trip_is_exact():
    s = make_status(step=3)
    m = convert.status_to_msg(s, "auv2")
    assert isinstance(m, VehicleStatusMsg)
    assert m.name == "auv2" and m.header.frame_id == "world"
    assert (m.header.stamp.sec, m.header.stamp.nanosec) == (0, 150_000_000)
    assert (m.orientation.w, m.orientation.x, m.orientation.y, m.orientation.z) == \
        tuple(s.orientation)
    assert list(m.neighbours) == [2, 3] and m.tx == 2**64 - 1 and m.saturated is True
    m2 = deserialize_message(serialize_message(m), VehicleStatusMsg)
    back = VehicleStatus(**convert.status_fields(m2, dt=DT))
    assert_status_equal(s, back)
    assert back.t == 0.15000000000000002
    # without dt the time comes from the stamp (ns precision)
    assert convert.status_fields(m2)["t"] == 0.15


def test_status_accepts_numpy_scalars_and_empty_neighbours():
    s = make_status()
    s = VehicleStatus(**{**asdict(s), "gamma": np.float64(0.25), "tx": np.int64(5),
                         "saturated": np.bool_(False), "neighbours": (), "estimates": (),
                         "estimate_sequences": (), "link_bounds": (), "link_sequences": (),
                         "link_assumptions": ()})
    back = VehicleStatus(**convert.status_fields(convert.status_to_msg(s, "auv1"), dt=DT))
    assert back.gamma == 0.25 and back.tx == 5 and back.saturated is False
    assert back.neighbours == () and back.estimates == ()


def test_odometry_and_path():
    s = make_status()
    o = convert.odometry_from_status(s, "auv2")
    assert type(o).__name__ == "Odometry"
    assert o.header.frame_id == "world" and o.child_frame_id == "auv2/base_link"
    assert (o.header.stamp.sec, o.header.stamp.nanosec) == (0, 150_000_000)
    p = o.pose.pose
    assert (p.position.x, p.position.y, p.position.z) == tuple(s.position)
    assert (p.orientation.w, p.orientation.x, p.orientation.y, p.orientation.z) == \
        tuple(s.orientation)
    tw = o.twist.twist
    assert (tw.linear.x, tw.linear.y, tw.linear.z) == tuple(s.linear_velocity)
    assert (tw.angular.x, tw.angular.y, tw.angular.z) == tuple(s.angular_velocity)
    assert convert.odometry_from_status(s, frame_id="map",
                                        child_frame_id="x/base").child_frame_id == "x/base"
    assert convert.odometry_from_status(s).child_frame_id == "vehicle1/base_link"
    from nav_msgs.msg import Odometry
    for name, frame in [("auv2", "world"), ("a", ""), ("auvé12", "map"), ("ab", "xyz")]:
        o = convert.odometry_from_status(s, name, frame_id=frame)
        assert deserialize_message(odometry_to_cdr(s, name, frame), Odometry) == o

    pts = np.array([[0.0, 1.0, 2.0], [3.0, 4.0, 5.5], [-1.0, 0.0, 1e-3]])
    from nav_msgs.msg import Path
    for frame, t, n in [("world", 2.5, 3), ("", 0.0, 1), ("mapé", 7.25, 2), ("ab", 1e-9, 0)]:
        assert deserialize_message(path_to_cdr(pts[:n], t, frame), Path) == \
            convert.path_msg(pts[:n], t, frame), (frame, t, n)
    path = convert.path_msg(pts, 2.5)
    assert type(path).__name__ == "Path" and path.header.frame_id == "world"
    assert (path.header.stamp.sec, path.header.stamp.nanosec) == (2, 500_000_000)
    assert len(path.poses) == 3
    got = [(q.pose.position.x, q.pose.position.y, q.pose.position.z) for q in path.poses]
    assert got == [tuple(r) for r in pts.tolist()]
    assert all(q.pose.orientation.w == 1.0 and q.header.frame_id == "world"
               for q in path.poses)
    assert convert.path_msg(pts, convert.time_msg(7.0), "map").poses[1].header.stamp.sec == 7
    with pytest.raises(ValueError):
        convert.path_msg(np.zeros((3, 2)), 0.0)


def test_status_head_reads_the_head_in_place():
    """The relay's and recorder's shortcut equals decoding, whatever the rest holds."""
    rng = np.random.default_rng(3)
    for n in range(20):
        f = rng.normal(size=12)
        m = VehicleStatusMsg(step=int(rng.integers(0, 2**62)), tx=int(rng.integers(0, 2**63)),
                             echoes=int(rng.integers(0, 2**40)), name="v" * n,
                             vehicle=int(rng.integers(-2**31, 2**31)), gamma=f[0],
                             pf_error=f[1], neighbours=list(range(n)), estimates=[0.5] * n)
        m.position.x, m.position.y, m.position.z = f[2:5]
        m.orientation.w, m.orientation.x, m.orientation.y, m.orientation.z = f[5:9]
        m.linear_velocity.x, m.linear_velocity.y, m.linear_velocity.z = f[9:12]
        m.header.frame_id = "f" * (3 * n)
        data = serialize_message(m)
        b = deserialize_message(data, VehicleStatusMsg)
        p, q, v = b.position, b.orientation, b.linear_velocity
        assert status_head(data) == (
            b.step, b.tx, b.echoes, b.gamma, b.pf_error, (p.x, p.y, p.z),
            (q.w, q.x, q.y, q.z), (v.x, v.y, v.z), b.vehicle)
    with pytest.raises(ValueError):
        status_head(b"\x00\x00" + bytes(200))          # big-endian: not ours
    with pytest.raises(ValueError):
        status_head(b"\x00\x01" + bytes(10))


def test_status_read_from_cdr_equals_the_generated_class_on_every_shape():
    """The analysis' reader and the vehicles' writer (cpf_msgs_py.status_cdr) against rclpy's
    own deserialization and serialization: strings and sequences of every length from 0
    (every alignment of what follows), each sequence its own length, non-finite and
    signed-zero values, bit for bit; and the odometry read from a status as the vehicle's."""
    rng = np.random.default_rng(11)
    specials = [math.nan, math.inf, -math.inf, -0.0, 5e-324, 1e308]
    for case in range(40):
        lengths = rng.integers(0, 6, size=6) if case else np.zeros(6, dtype=int)
        s = make_status(step=int(rng.integers(0, 2**40)))
        fields = {**asdict(s),
                  "gamma": float(rng.choice(specials)) if case % 3 == 0 else rng.normal(),
                  "neighbours": tuple(int(j) for j in rng.integers(-2**31, 2**31,
                                                                   lengths[0])),
                  "estimates": tuple(rng.normal(size=lengths[1]).tolist()),
                  "estimate_sequences": tuple(int(q) for q in rng.integers(0, 2**63,
                                                                           lengths[2])),
                  "link_bounds": tuple(rng.choice(specials, lengths[3]).tolist()),
                  "link_sequences": tuple(int(q) for q in rng.integers(0, 2**63, lengths[4])),
                  "link_assumptions": tuple(int(a) for a in rng.integers(0, 3, lengths[5])),
                  "offset_estimates": tuple(rng.choice(specials, lengths[1]).tolist()),
                  "offset_bounds": tuple(rng.normal(size=lengths[1]).tolist()),
                  "saturated": bool(case % 2), "estimate_assumption": case % 3}
        name = "auv" + "x" * (case % 7) + "é" * (case % 2)
        m = convert.status_to_msg(VehicleStatus(**fields), name, frame_id="w" * (case % 5))
        data = serialize_message(m)
        written = bytes(status_to_cdr(VehicleStatus(**fields), name, "w" * (case % 5)))
        assert len(written) <= len(data)       # Fast CDR's buffer may end in unused padding
        # the recorder's odometry of a lockstep status is the vehicle's own, bit for bit
        odometry = odometry_to_cdr(VehicleStatus(**fields), name, "o" * (case % 3))
        assert status_odometry_cdr(data, name, "o" * (case % 3)) == odometry
        assert status_odometry_cdr(written, name, "o" * (case % 3)) == odometry
        for decoded in (convert.status_fields(deserialize_message(written, VehicleStatusMsg),
                                              dt=DT), status_from_cdr(written, DT)[1]):
            assert_status_equal(VehicleStatus(**fields), VehicleStatus(**decoded))
        assert status_from_cdr(written, DT)[0] == name
        name, read = status_from_cdr(data, DT)
        assert name == m.name
        expected = VehicleStatus(**convert.status_fields(deserialize_message(
            data, VehicleStatusMsg), dt=DT))
        assert_status_equal(expected, VehicleStatus(**read))
        assert [type(x) for x in read["neighbours"]] == [int] * lengths[0]
    with pytest.raises(ValueError):
        status_from_cdr(b"\x00\x00" + bytes(300), DT)          # big-endian: not ours
    with pytest.raises(struct.error):
        status_from_cdr(data[:-20], DT)                         # cut short
    with pytest.raises(ValueError):
        status_odometry_cdr(b"\x00\x00" + bytes(300), "auv1")
    with pytest.raises(ValueError):
        status_odometry_cdr(data[:140], "auv1")                 # cut short


def test_a_step_is_read_in_place_for_each_vehicle_of_its_run():
    """The vehicles' Step reader (cpf_msgs_py.step_cdr) against the generated class: names
    of every length (every alignment), each vehicle's own count, with the link tags in place
    as the base sends them; a Step of other vehicles, or with other counts, is not one."""
    rng = np.random.default_rng(5)
    for n in (1, 2, 3, 7, 32, 64, 200):
        names = [f"v{i}" + "x" * int(rng.integers(0, 6)) + "é" * (i % 2) for i in range(n)]
        counts = [int(c) for c in rng.integers(0, 2**32, n)]
        tags = [i % 256 for i in range(8 * n)]
        m = Step(step=int(rng.integers(0, 2**62)), t=0.05 * 3, vehicles=names,
                 inbox_counts=counts, link_macs=tags)
        data = serialize_message(m)
        for i, name in enumerate(names):
            head = StepReader(names, name).read(data)
            assert head == (m.step, counts[i])
        other = [*names[:-1], names[-1] + "y"]
        assert StepReader(other, other[0]).read(data) is None
        fewer = serialize_message(Step(step=1, vehicles=names, inbox_counts=counts[:-1],
                                       link_macs=tags))
        assert StepReader(names, names[0]).read(fewer) is None
        assert StepReader(names, names[0]).read(data[:-1]) is None
        reader, renamed = StepReader(names, names[0]), [*names[:-1], names[-1][:-1] + "z"]
        assert reader.read(data) == (m.step, counts[0])        # then the same names again:
        assert reader.read(serialize_message(Step(step=2, vehicles=renamed, inbox_counts=counts,
                                                  link_macs=tags))) is None
        assert reader.read(data) == (m.step, counts[0])
        assert len(data) <= topics.step_bytes_max(names)      # a genuine Step is not junk


# --- the message definitions --------------------------------------------------------------------

def test_a_status_batch_is_the_generated_class_and_gives_its_pieces_back_as_they_were():
    """StatusBatch written by one join and read in place equals the generated class, for any
    count and lengths (0 and lengths that leave the data unaligned included)."""
    from cpf_msgs.msg import StatusBatch
    rng = np.random.default_rng(7)
    for n in range(6):
        pieces = [rng.integers(0, 256, size=int(rng.integers(0, 40)), dtype=np.uint8).tobytes()
                  for _ in range(n)]
        data = batch_to_cdr(pieces)
        assert data == serialize_message(StatusBatch(sizes=[len(x) for x in pieces],
                                                     data=b"".join(pieces)))
        assert batch_pieces(data, n) == pieces
        assert batch_pieces(data + bytes(3), n) == pieces      # Fast CDR's trailing padding
    real = serialize_message(VehicleStatusMsg(step=4, vehicle=1, name="auv2"))
    assert status_head(batch_pieces(batch_to_cdr([real]), 3)[0]).step == 4
    # each piece with the vehicle its head names; -1 for one of no vehicle or no status
    stray = serialize_message(VehicleStatusMsg(step=4, vehicle=3, name="auv4"))
    assert batch_statuses(batch_to_cdr([real, stray, b"junk"]), 3) == [
        (1, real), (-1, stray), (-1, b"junk")]


@pytest.mark.parametrize("data, why", [
    (b"\x00\x00\x00\x00" + bytes(12), "not a little-endian"),       # big-endian
    (batch_to_cdr([b"a", b"b", b"c", b"d"]), "more than 3"),
    (batch_to_cdr([b"abc"])[:-1], "sizes are not its data"),           # cut in the data
    (batch_to_cdr([b"abc", b"de"])[:14], "cut short"),                # cut in the sizes
    (b"\x00\x01\x00\x00" + struct.pack("<3I", 1, 5, 4) + bytes(5), "sizes are not its data"),
], ids=["encoding", "too-many", "cut-data", "cut-sizes", "sizes-not-data"])
def test_a_status_batch_that_is_not_one_is_refused(data, why):
    with pytest.raises(ValueError, match=why):
        batch_pieces(data, 3)


def test_message_definitions():
    assert (CoordinationPacket.DATA, CoordinationPacket.ECHO, CoordinationPacket.BROADCAST) == \
        (0, 1, -1)
    assert (RunControl.RUNNING, RunControl.DONE, RunControl.ABORTED) == (0, 1, 2)
    assert list(CoordinationPacket.get_fields_and_field_types()) == [
        "mac", "header", "step", "sender", "receiver", "sequence", "kind", "gamma",
        "gamma_dot", "v_r", "v_tilde", "omega_bar", "echoed_delay", "data_stamp", "clocked",
        "clock_stamp", "received_at", "handshake", "stamped", "sent_at", "data_sent_at",
        "modem_stamp"]
    assert list(Step.get_fields_and_field_types().items()) == [
        ("mac", "uint8[8]"), ("link_macs", "sequence<uint8>"), ("step", "int64"),
        ("t", "double"), ("vehicles", "sequence<string>"), ("inbox_counts", "sequence<uint32>")]
    assert list(Ack.get_fields_and_field_types().items()) == [
        ("mac", "uint8[8]"), ("step", "int64"), ("participant", "string"), ("sent", "uint32"),
        ("vehicles", "sequence<string>"), ("deliveries", "sequence<uint32>"),
        ("diverged_at", "double"), ("divergence_cause", "string")]
    assert list(RunControl.get_fields_and_field_types().items()) == [
        ("mac", "uint8[8]"), ("link_macs", "sequence<uint8>"), ("state", "uint8"),
        ("last_step", "int64"), ("reason", "string")]
    assert list(Scenario.get_fields_and_field_types().items()) == [
        ("mac", "uint8[8]"), ("link_macs", "sequence<uint8>"), ("nonce", "uint8[16]"),
        ("yaml", "string")]
    assert list(Delivery.get_fields_and_field_types().items()) == [
        ("mac", "uint8[8]"), ("link_macs", "sequence<uint8>"), ("vehicle", "string"),
        ("step", "int64"), ("packets", "sequence<cpf_msgs/CoordinationPacket>")]
    assert list(RelayStats.get_fields_and_field_types()) == [
        "mac", "header", "step", "received", "delivered", "lost", "rejected",
        "rejected_bad_mac", "rejected_replay", "rejected_stale", "rejected_malformed",
        "rejected_unknown_sender", "in_flight", "waiting_for"]
    fields = VehicleStatusMsg.get_fields_and_field_types()
    assert list(fields) == [
        "mac", "step", "tx", "echoes", "gamma", "pf_error", "position", "orientation",
        "linear_velocity", "vehicle", "header", "name", "gamma_dot", "v_tilde", "omega_bar",
        "desired", "angular_velocity", "tracking_error", "lyapunov", "trigger_index",
        "estimate_error",
        "estimate_bound", "threshold", "estimate_assumption", "neighbours", "estimates",
        "estimate_sequences", "link_bounds", "link_sequences", "link_assumptions",
        "offsets", "rx", "rx_rejected", "odom_stale", "saturated"]
    assert fields["neighbours"] == "sequence<int32>" and fields["tx"] == "uint64"
    # every field is commented in the .msg files (comments show in `ros2 interface show`)
    for name in ("CoordinationPacket", "VehicleStatus", "Step", "Ack", "RunControl",
                 "RelayStats", "Delivery", "Scenario"):
        for line in find_msg_file(f"cpf_msgs/msg/{name}").read_text().splitlines():
            if line.strip() and not line.lstrip().startswith("#"):
                assert "#" in line, f"{name}.msg: uncommented field {line!r}"


# --- schema: MCAP (mcap_ros2) and rosbags can decode with it -------------------------------------

def test_schema_text_format():
    text = ros2msg_schema("cpf_msgs/msg/VehicleStatus")
    own = find_msg_file("cpf_msgs/VehicleStatus").read_text()
    assert text.startswith(own)
    assert text == ros2msg_schema("cpf_msgs/VehicleStatus")
    sections = text.split("\n" + DELIMITER + "\n")
    assert sections[0] == own
    names = [s.splitlines()[0] for s in sections[1:]]
    # depth first, each dependency's own dependencies in sorted order, each type once
    assert names == ["MSG: geometry_msgs/Point", "MSG: geometry_msgs/Quaternion",
                     "MSG: geometry_msgs/Vector3", "MSG: std_msgs/Header",
                     "MSG: builtin_interfaces/Time"]
    header = find_msg_file("std_msgs/msg/Header").read_text()
    assert sections[4] == "MSG: std_msgs/Header\n" + header
    assert len(DELIMITER) == 80 and set(DELIMITER) == {"="}
    odom = [s.splitlines()[0] for s in
            ros2msg_schema("nav_msgs/msg/Odometry").split("\n" + DELIMITER + "\n")[1:]]
    assert odom == ["MSG: geometry_msgs/PoseWithCovariance", "MSG: geometry_msgs/Pose",
                    "MSG: geometry_msgs/Point", "MSG: geometry_msgs/Quaternion",
                    "MSG: geometry_msgs/TwistWithCovariance", "MSG: geometry_msgs/Twist",
                    "MSG: geometry_msgs/Vector3", "MSG: std_msgs/Header",
                    "MSG: builtin_interfaces/Time"]


def _odometry_sample():
    return convert.odometry_from_status(make_status(), "auv1")


def _fill_covariance(o):
    o.pose.covariance = [float(i) / 7.0 for i in range(36)]
    o.twist.covariance = [-float(i) for i in range(36)]
    return o


@pytest.mark.parametrize("type_name", ["cpf_msgs/msg/VehicleStatus", "nav_msgs/msg/Odometry"])
def test_schema_lets_mcap_ros2_decode(type_name):
    from mcap.reader import make_reader
    from mcap.writer import Writer
    from mcap_ros2.decoder import DecoderFactory

    if type_name.endswith("VehicleStatus"):
        msg = convert.status_to_msg(make_status(), "auv2")
    else:
        msg = _fill_covariance(_odometry_sample())
    buf = io.BytesIO()
    w = Writer(buf)
    w.start(profile="ros2", library="cpf-test")
    sid = w.register_schema(name=type_name, encoding="ros2msg",
                            data=ros2msg_schema(type_name).encode())
    cid = w.register_channel(topic="/t", message_encoding="cdr", schema_id=sid)
    w.add_message(channel_id=cid, log_time=150_000_000, data=serialize_message(msg),
                  publish_time=150_000_000)
    w.finish()
    buf.seek(0)
    decoded = [d for _, _, _, d in
               make_reader(buf, decoder_factories=[DecoderFactory()]).iter_decoded_messages()]
    assert len(decoded) == 1
    d = decoded[0]
    assert d.header.stamp.sec == 0 and d.header.stamp.nanosec == 150_000_000
    if type_name.endswith("VehicleStatus"):
        s = make_status()
        assert d.name == "auv2" and d.step == 3 and d.vehicle == 1
        assert bits(d.gamma) == bits(s.gamma) and bits(d.omega_bar) == bits(-0.0)
        assert (d.position.x, d.position.y, d.position.z) == tuple(s.position)
        assert (d.orientation.w, d.orientation.z) == (s.orientation[0], s.orientation[3])
        assert list(d.neighbours) == [2, 3]
        assert [bits(e) for e in d.estimates] == [bits(e) for e in s.estimates]
        assert d.tx == 2**64 - 1 and d.rx == 123456789 and d.saturated is True
    else:
        assert d.child_frame_id == "auv1/base_link"
        assert d.pose.pose.position.x == 10.0
        assert list(d.pose.covariance) == [float(i) / 7.0 for i in range(36)]
        assert list(d.twist.covariance) == [-float(i) for i in range(36)]
        assert d.twist.twist.linear.x == 1.25


@pytest.mark.parametrize("type_name", ["cpf_msgs/msg/VehicleStatus", "nav_msgs/msg/Odometry",
                                       "cpf_msgs/msg/CoordinationPacket", "cpf_msgs/msg/Step"])
def test_schema_lets_rosbags_decode(type_name):
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(ros2msg_schema(type_name), type_name))
    # the structure rosbags parsed is exactly the one rosidl built (same RIHS01 type hash,
    # which covers field names, types, order and nested types)
    assert store.hash_rihs01(type_name) == type_description_hash(type_name)
    if type_name.endswith("VehicleStatus"):
        s = make_status()
        d = store.deserialize_cdr(serialize_message(convert.status_to_msg(s, "auv3")),
                                  type_name)
        assert d.name == "auv3" and d.step == 3 and d.header.stamp.nanosec == 150_000_000
        assert d.position.y == s.position[1] and d.desired.z == 1e300
        assert d.estimates.tolist() == list(s.estimates)
        assert d.neighbours.tolist() == [2, 3] and d.tx == 2**64 - 1
        assert d.saturated is True and d.trigger_index == s.trigger_index
    elif type_name.endswith("Odometry"):
        d = store.deserialize_cdr(serialize_message(_fill_covariance(_odometry_sample())),
                                  type_name)
        assert d.child_frame_id == "auv1/base_link"
        assert d.pose.covariance.tolist() == [float(i) / 7.0 for i in range(36)]
        assert d.twist.twist.angular.z == -0.02
    elif type_name.endswith("CoordinationPacket"):
        p = make_packet()
        d = store.deserialize_cdr(serialize_message(convert.packet_to_msg(p, 3)), type_name)
        assert (d.step, d.sender, d.receiver, d.sequence, d.kind) == (3, 2, -1, 17, 0)
        assert d.gamma == p.gamma and d.echoed_delay == p.echoed_delay
    else:
        m = Step(step=9, t=0.45, vehicles=["auv1", "auv2"], inbox_counts=[0, 3])
        d = store.deserialize_cdr(serialize_message(m), type_name)
        assert (d.step, d.t, d.vehicles, d.inbox_counts.tolist()) == \
            (9, 0.45, ["auv1", "auv2"], [0, 3])


def test_schema_unknown_type():
    with pytest.raises(MessageDefinitionNotFound, match="cpf_msgs/msg/NoSuchThing"):
        ros2msg_schema("cpf_msgs/msg/NoSuchThing")
    with pytest.raises(MessageDefinitionNotFound, match="no_such_pkg/msg/Foo"):
        ros2msg_schema("no_such_pkg/Foo")
    with pytest.raises(MessageDefinitionNotFound, match="not understood"):
        ros2msg_schema("not a type")


# --- YAML / CSV like ros2 topic echo -------------------------------------------------------------

def test_yaml_point():
    from geometry_msgs.msg import Point

    assert message_to_yaml(Point(x=1.0, y=-2.5, z=0.1)) == "x: 1.0\ny: -2.5\nz: 0.1\n"
    assert message_to_yaml(Point(x=1e20, y=float("nan"), z=float("-inf"))) == \
        "x: 1.0e+20\ny: .nan\nz: -.inf\n"
    # ros2cli's --flow-style puts sequences in flow style; message mappings stay block
    assert message_to_yaml(Point(x=3.0), flow_style=True) == "x: 3.0\ny: 0.0\nz: 0.0\n"
    assert message_to_csv(Point(x=1.0, y=-2.5, z=0.1)) == "1.0,-2.5,0.1"


def test_yaml_nested_and_arrays():
    from geometry_msgs.msg import PointStamped

    m = PointStamped()
    m.header.stamp = convert.time_msg(1.5)
    m.header.frame_id = "world"
    m.point.x, m.point.y, m.point.z = 1.0, -2.5, 4.0
    assert message_to_yaml(m) == textwrap.dedent("""\
        header:
          stamp:
            sec: 1
            nanosec: 500000000
          frame_id: world
        point:
          x: 1.0
          y: -2.5
          z: 4.0
        """)
    s = Step(mac=[1, 2, 3, 4, 5, 6, 7, 255], step=7, t=0.35, vehicles=["auv1", "auv2"],
             inbox_counts=[0, 2])
    mac_block = "mac:\n" + "".join(f"- {b}\n" for b in (1, 2, 3, 4, 5, 6, 7, 255))
    assert message_to_yaml(s) == mac_block + textwrap.dedent("""\
        link_macs: []
        step: 7
        t: 0.35
        vehicles:
        - auv1
        - auv2
        inbox_counts:
        - 0
        - 2
        """)
    # rosidl names float64 'double' (IDL), and ros2cli prints that name
    assert message_to_yaml(s, no_arr=True) == textwrap.dedent("""\
        mac: '<array type: uint8[8]>'
        link_macs: '<sequence type: uint8, length: 0>'
        step: 7
        t: 0.35
        vehicles: '<sequence type: string, length: 2>'
        inbox_counts: '<sequence type: uint32, length: 2>'
        """)
    assert message_to_yaml(s, flow_style=True) == \
        "mac: [1, 2, 3, 4, 5, 6, 7, 255]\nlink_macs: []\nstep: 7\nt: 0.35\n" \
        "vehicles: [auv1, auv2]\n" \
        "inbox_counts: [0, 2]\n"
    assert message_to_csv(s) == "1,2,3,4,5,6,7,255,,7,0.35,auv1,auv2,0,2"
    assert message_to_csv(s, no_arr=True) == \
        "<array type: uint8[8]>,<sequence type: uint8, length: 0>,7,0.35," \
        "<sequence type: string, length: 2>," \
        "<sequence type: uint32, length: 2>"
    zero_mac = "mac:\n" + "- 0\n" * 8
    r = RunControl(state=RunControl.ABORTED, last_step=41, reason="vehicle auv2 died")
    assert message_to_yaml(r) == zero_mac + \
        "link_macs: []\nstate: 2\nlast_step: 41\nreason: vehicle auv2 died\n"
    assert message_to_yaml(r, no_str=True) == \
        zero_mac + "link_macs: []\nstate: 2\nlast_step: 41\nreason: '<string length: <17>>'\n"
    assert message_to_yaml(r, truncate_length=7) == \
        "mac:\n" + "- 0\n" * 7 + "- '...'\n" + \
        "link_macs: []\nstate: 2\nlast_step: 41\nreason: vehicle...\n"
    a = Ack(step=-1, participant="relay", sent=0, vehicles=[], deliveries=[],
            diverged_at=math.nan)
    assert message_to_yaml(a) == zero_mac + (
        "step: -1\nparticipant: relay\nsent: 0\nvehicles: []\n"
        "deliveries: []\ndiverged_at: .nan\ndivergence_cause: ''\n")
    assert message_to_csv(a) == "0,0,0,0,0,0,0,0,-1,relay,0,,,nan,"


def test_yaml_fixed_arrays_and_truncation():
    from nav_msgs.msg import Odometry

    o = _fill_covariance(Odometry())
    d = message_to_ordereddict(o)
    assert list(d) == ["header", "child_frame_id", "pose", "twist"]
    assert list(d["pose"]) == ["pose", "covariance"]
    cov = d["pose"]["covariance"]
    assert isinstance(cov, list) and len(cov) == 36 and type(cov[1]) is float
    assert cov[7] == 1.0
    assert message_to_ordereddict(o, no_arr=True)["pose"]["covariance"] == \
        "<array type: double[36]>"
    t = message_to_ordereddict(o, truncate_length=2)["twist"]["covariance"]
    assert t == [-0.0, -1.0, "..."]
    y = message_to_yaml(o, truncate_length=2)
    assert "  covariance:\n  - 0.0\n  - 0.14285714285714285\n  - '...'\n" in y
    vs = message_to_yaml(VehicleStatusMsg(neighbours=[2, 3], estimates=[0.5, 1e-7]),
                         no_arr=True)
    assert "neighbours: '<sequence type: int32, length: 2>'\n" in vs
    assert "estimates: '<sequence type: double, length: 2>'\n" in vs
    assert "saturated: false\n" in vs


def test_get_message_class():
    from geometry_msgs.msg import Point

    assert get_message_class("geometry_msgs/msg/Point") is Point
    assert get_message_class("geometry_msgs/Point") is Point
    assert get_message_class("cpf_msgs/msg/VehicleStatus") is VehicleStatusMsg
    with pytest.raises(MessageTypeError, match="no_such_pkg/msg/Thing"):
        get_message_class("no_such_pkg/msg/Thing")
    with pytest.raises(MessageTypeError, match="geometry_msgs/msg/NoSuchType"):
        get_message_class("geometry_msgs/NoSuchType")
    with pytest.raises(MessageTypeError, match="not of the form"):
        get_message_class("Point")
    assert issubclass(MessageTypeError, ValueError)


def test_helpers_import_without_ros():
    code = textwrap.dedent("""
        import sys
        for name in ("rclpy", "cpf_msgs", "builtin_interfaces", "nav_msgs", "geometry_msgs"):
            sys.modules[name] = None          # any import of them now fails
        import cpf_msgs_py, cpf_msgs_py.schema, cpf_msgs_py.convert, cpf_msgs_py.yaml_dump
        text = cpf_msgs_py.schema.ros2msg_schema("cpf_msgs/msg/CoordinationPacket")
        print(json.dumps([text.splitlines()[0], cpf_msgs_py.INTERFACE_DIR.name]))
    """).replace("import sys", "import sys, json")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    first, folder = json.loads(out)
    assert first.startswith("# One transmission") and folder == "cpf_msgs"
