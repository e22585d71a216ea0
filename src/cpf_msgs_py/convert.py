"""Conversions between the ROS-free dataclasses and ROS messages: packets both ways, vehicle
statuses (duck-typed, so this adapter needs no vehicle package) to VehicleStatus and Odometry
and back to fields, acoustic frame records both ways, points to a nav_msgs/Path. Times come
from the integer `step`, never from a header stamp: docs/interfaces.md, "Time on the wire".
ROS message classes are imported inside the functions, so the module imports without ROS.
"""
from __future__ import annotations

import math
import struct
from typing import Any

import numpy as np

from cpf_coordination.acoustic.records import FrameRecord
from cpf_coordination.packets import Kind, Packet

__all__ = ["time_msg", "clock_cdr", "time_float", "packet_to_msg", "msg_to_packet",
           "status_to_msg", "status_fields", "frame_log_msg",
           "frame_records", "odometry_from_status", "path_msg"]

_NS = 1_000_000_000


def time_msg(t: float):
    """Sim time `t` (s) -> builtin_interfaces/Time, rounded to the nearest nanosecond."""
    from builtin_interfaces.msg import Time  # lazy: no ROS at import

    sec, ns = _sec_ns(t)
    return Time(sec=sec, nanosec=ns)


def clock_cdr(t: float) -> bytes:
    """The rosgraph_msgs/Clock of sim time `t` serialized (little-endian CDR: the header, then
    `time_msg(t)`'s sec and nanosec), for `Publisher.publish`: the clock publishes one a
    step, and building the message costs it five times what these bytes do."""
    return _CLOCK_CDR.pack(_CDR_LE, *_sec_ns(t))


_CLOCK_CDR = struct.Struct("<4siI")
_CDR_LE = b"\x00\x01\x00\x00"          # the encapsulation header of little-endian CDR


def _sec_ns(t: float) -> tuple[int, int]:
    t = float(t)
    if not math.isfinite(t):
        raise ValueError(f"cannot stamp a non-finite time {t!r}")
    sec = math.floor(t)
    ns = round((t - sec) * 1e9)   # t - floor(t) is exact in binary floating point
    if ns >= _NS:
        sec, ns = sec + 1, ns - _NS
    return int(sec), int(ns)


def time_float(msg) -> float:
    """builtin_interfaces/Time (or anything with sec, nanosec) -> seconds as float."""
    return msg.sec + msg.nanosec / 1e9


def _stamp(stamp):
    """A float time or a builtin_interfaces/Time -> builtin_interfaces/Time."""
    if hasattr(stamp, "sec") and hasattr(stamp, "nanosec"):
        return stamp
    return time_msg(stamp)


# --- CoordinationPacket ------------------------------------------------------------------------

def packet_to_msg(packet: Packet, step: int, frame_id: str = ""):
    """Packet sent at lockstep step `step` -> cpf_msgs/CoordinationPacket.

    header.stamp = packet.stamp rounded to ns (for viewers and `ros2 topic echo`); the exact
    send time travels as `step` (see the module docstring).
    """
    from cpf_msgs.msg import CoordinationPacket  # lazy: no ROS at import

    m = CoordinationPacket()
    m.header.stamp = time_msg(packet.stamp)
    m.header.frame_id = frame_id
    m.step = int(step)
    m.sender = int(packet.sender)
    m.receiver = int(packet.receiver)
    m.sequence = int(packet.sequence)
    m.kind = int(packet.kind)
    m.gamma = float(packet.gamma)
    m.gamma_dot = float(packet.gamma_dot)
    m.v_r = float(packet.v_r)
    m.v_tilde = float(packet.v_tilde)
    m.omega_bar = float(packet.omega_bar)
    m.echoed_delay = float(packet.echoed_delay)
    m.data_stamp = float(packet.data_stamp)
    m.clocked = bool(packet.clocked)
    m.clock_stamp = float(packet.stamp)
    m.received_at = float(packet.received_at)
    m.handshake = bool(packet.handshake)
    m.stamped = bool(packet.stamped)
    m.sent_at = float(packet.sent_at)
    m.data_sent_at = float(packet.data_sent_at)
    m.modem_stamp = float(packet.modem_at)
    return m


def msg_to_packet(msg, dt: float) -> Packet:
    """cpf_msgs/CoordinationPacket -> Packet, with stamp = msg.step * dt EXACTLY.

    The header stamp is ignored on purpose: it is rounded to the nanosecond and would break
    the bit-exact equivalence of the distributed and the in-process runs (module docstring).
    `data_stamp` and `echoed_delay` are float64 fields and come back exactly.
    """
    return Packet(
        stamp=msg.clock_stamp if msg.clocked else msg.step * dt,
        sender=int(msg.sender),
        receiver=int(msg.receiver),
        sequence=int(msg.sequence),
        kind=Kind(msg.kind),
        gamma=msg.gamma,
        gamma_dot=msg.gamma_dot,
        v_r=msg.v_r,
        v_tilde=msg.v_tilde,
        omega_bar=msg.omega_bar,
        echoed_delay=msg.echoed_delay,
        data_stamp=msg.data_stamp,
        clocked=bool(msg.clocked),
        received_at=msg.received_at,
        handshake=bool(msg.handshake),
        stamped=bool(msg.stamped),
        sent_at=msg.sent_at,
        data_sent_at=msg.data_sent_at,
        modem_at=msg.modem_stamp,
    )


# --- VehicleStatus -----------------------------------------------------------------------------

def _vec3(target, values, names=("x", "y", "z")) -> None:
    v = np.asarray(values, dtype=float).reshape(3)
    for name, x in zip(names, v, strict=True):
        setattr(target, name, float(x))


def status_to_msg(status, name: str, frame_id: str = "world"):
    """A vehicle status -> cpf_msgs/VehicleStatus (header.stamp = status.t rounded to ns)."""
    from cpf_msgs.msg import VehicleStatus as VehicleStatusMsg  # lazy: no ROS at import

    m = VehicleStatusMsg()
    m.header.stamp = time_msg(status.t)
    m.header.frame_id = frame_id
    m.step = int(status.step)
    m.vehicle = int(status.vehicle)
    m.name = str(name)
    m.gamma = float(status.gamma)
    m.gamma_dot = float(status.gamma_dot)
    m.v_tilde = float(status.v_tilde)
    m.omega_bar = float(status.omega_bar)
    _vec3(m.position, status.position)
    _vec3(m.desired, status.desired)
    w, x, y, z = (float(q) for q in np.asarray(status.orientation, dtype=float).reshape(4))
    m.orientation.w, m.orientation.x, m.orientation.y, m.orientation.z = w, x, y, z
    _vec3(m.linear_velocity, status.linear_velocity)
    _vec3(m.angular_velocity, status.angular_velocity)
    m.pf_error = float(status.pf_error)
    m.tracking_error = float(status.tracking_error)
    m.lyapunov = float(status.lyapunov)
    m.trigger_index = float(status.trigger_index)
    m.estimate_error = float(status.estimate_error)
    m.estimate_bound = float(status.estimate_bound)
    m.threshold = float(status.threshold)
    m.estimate_assumption = int(status.estimate_assumption)
    m.neighbours = [int(j) for j in status.neighbours]
    m.estimates = [float(e) for e in status.estimates]
    m.estimate_sequences = [int(q) for q in status.estimate_sequences]
    m.link_bounds = [float(b) for b in status.link_bounds]
    m.link_sequences = [int(q) for q in status.link_sequences]
    m.link_assumptions = [int(a) for a in status.link_assumptions]
    m.tx = int(status.tx)
    m.echoes = int(status.echoes)
    m.rx = int(status.rx)
    m.rx_rejected = int(status.rx_rejected)
    m.odom_stale = int(status.odom_stale)
    m.saturated = bool(status.saturated)
    m.offsets = [float(x) for pair in zip(status.offset_estimates, status.offset_bounds,
                                          strict=True) for x in pair]
    return m


def status_fields(msg, dt: float | None = None) -> dict[str, Any]:
    """cpf_msgs/VehicleStatus -> the fields of `cpf_vehicle.status.VehicleStatus`, each
    exactly as sent (`VehicleStatus(**status_fields(msg, dt))` round-trips).

    `t`: with `dt` given, t = msg.step * dt exactly (the runtime's t); without it, t is read
    from the header stamp (nanosecond precision; see the module docstring). The vehicle's name
    is in `msg.name` (the dataclass has no name field).
    """
    t = msg.step * dt if dt is not None else time_float(msg.header.stamp)
    o = msg.orientation
    return dict(
        step=int(msg.step),
        t=t,
        vehicle=int(msg.vehicle),
        gamma=msg.gamma,
        gamma_dot=msg.gamma_dot,
        v_tilde=msg.v_tilde,
        omega_bar=msg.omega_bar,
        position=np.array([msg.position.x, msg.position.y, msg.position.z]),
        desired=np.array([msg.desired.x, msg.desired.y, msg.desired.z]),
        orientation=np.array([o.w, o.x, o.y, o.z]),
        linear_velocity=np.array([msg.linear_velocity.x, msg.linear_velocity.y,
                                  msg.linear_velocity.z]),
        angular_velocity=np.array([msg.angular_velocity.x, msg.angular_velocity.y,
                                   msg.angular_velocity.z]),
        pf_error=msg.pf_error,
        tracking_error=msg.tracking_error,
        lyapunov=msg.lyapunov,
        trigger_index=msg.trigger_index,
        estimate_error=msg.estimate_error,
        estimate_bound=msg.estimate_bound,
        threshold=msg.threshold,
        estimate_assumption=int(msg.estimate_assumption),
        neighbours=tuple(int(j) for j in msg.neighbours),
        estimates=tuple(float(e) for e in msg.estimates),
        estimate_sequences=tuple(int(q) for q in msg.estimate_sequences),
        link_bounds=tuple(float(b) for b in msg.link_bounds),
        link_sequences=tuple(int(q) for q in msg.link_sequences),
        link_assumptions=tuple(int(a) for a in msg.link_assumptions),
        tx=int(msg.tx),
        echoes=int(msg.echoes),
        rx=int(msg.rx),
        rx_rejected=int(msg.rx_rejected),
        saturated=bool(msg.saturated),
        odom_stale=int(msg.odom_stale),
        offset_estimates=tuple(float(e) for e in msg.offsets[0::2]),
        offset_bounds=tuple(float(b) for b in msg.offsets[1::2]),
    )


# --- FrameLog (acoustic channel) --------------------------------------------------------------

def frame_log_msg(step: int, dt: float, records: list[FrameRecord]):
    """The frame records decided when step `step` closed -> cpf_msgs/FrameLog."""
    from cpf_msgs.msg import FrameLog  # lazy: no ROS at import
    from cpf_msgs.msg import FrameRecord as FrameRecordMsg

    m = FrameLog(step=int(step))
    m.header.stamp = time_msg(step * dt)
    m.frames = [FrameRecordMsg(
        sender=r.sender, receiver=r.receiver, kind=r.kind, sequence=r.sequence, step=r.step,
        t_send=float(r.t_send), t_arrive=float(r.t_arrive), distance=float(r.distance),
        duration=float(r.duration), mac_wait=float(r.mac_wait), outcome=r.outcome,
        decided=r.decided) for r in records]
    return m


def frame_records(msg) -> list[FrameRecord]:
    """cpf_msgs/FrameLog -> its FrameRecords, every field exactly as sent."""
    return [FrameRecord(int(f.sender), int(f.receiver), int(f.kind), int(f.sequence),
                        int(f.step), f.t_send, f.t_arrive, f.distance, f.duration, f.mac_wait,
                        int(f.outcome), int(f.decided)) for f in msg.frames]


# --- nav_msgs ----------------------------------------------------------------------------------

def odometry_from_status(status, name: str | None = None,
                         frame_id: str = "world", child_frame_id: str | None = None):
    """A vehicle status -> nav_msgs/Odometry.

    pose = position + orientation in `frame_id`; twist = the body-frame linear and angular
    velocities, i.e. in `child_frame_id` (default '<name>/base_link', or
    'vehicle<i>/base_link' without a name), as Odometry prescribes. Covariances are zero.
    """
    from nav_msgs.msg import Odometry  # lazy: no ROS at import

    if child_frame_id is None:
        child_frame_id = f"{name if name else f'vehicle{status.vehicle}'}/base_link"
    m = Odometry()
    m.header.stamp = time_msg(status.t)
    m.header.frame_id = frame_id
    m.child_frame_id = child_frame_id
    _vec3(m.pose.pose.position, status.position)
    w, x, y, z = (float(q) for q in np.asarray(status.orientation, dtype=float).reshape(4))
    q = m.pose.pose.orientation
    q.w, q.x, q.y, q.z = w, x, y, z
    _vec3(m.twist.twist.linear, status.linear_velocity)
    _vec3(m.twist.twist.angular, status.angular_velocity)
    return m


def path_msg(points: Any, stamp, frame_id: str = "world"):
    """(N, 3) points -> nav_msgs/Path (every pose stamped `stamp`, identity orientation).

    `stamp`: sim time in seconds or a builtin_interfaces/Time.
    """
    from geometry_msgs.msg import PoseStamped  # lazy: no ROS at import
    from nav_msgs.msg import Path

    pts = np.asarray(points, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"path_msg expects an (N, 3) array of points, got shape {pts.shape}")
    st = _stamp(stamp)
    m = Path()
    m.header.stamp = st
    m.header.frame_id = frame_id
    poses = []
    for x, y, z in pts.tolist():
        p = PoseStamped()
        p.header.stamp = st
        p.header.frame_id = frame_id
        p.pose.position.x, p.pose.position.y, p.pose.position.z = x, y, z
        p.pose.orientation.w = 1.0
        poses.append(p)
    m.poses = poses
    return m
