"""A serialized cpf_msgs/VehicleStatus read straight from its little-endian CDR, without the
generated message class: `status_from_cdr(data, dt)` -> (name, the fields of
`cpf_vehicle.status.VehicleStatus`), equal to `status_fields(deserialize_message(...), dt)`;
`status_head(data)` reads only its fixed-size head, for the relay and the recorder; and
`status_to_cdr(status, name)` writes one, which decodes as `status_to_msg(status, name)`,
and `odometry_to_cdr` and `path_to_cdr` the vehicle's nav_msgs/Odometry and Path likewise
(`status_odometry_cdr` the odometry of a serialized status, the same bytes).

Why: rebuilding a run reads every status of every step (32 vehicles x 400 steps = 12 800),
and the generated class's constructor and field setters took ~2/3 of the run folder's
analysis; a vehicle writes one every step, and building the message took most of its
lockstep cost after the mathematics. The layout is VehicleStatus.msg's field order under
plain CDR (XCDR1, which Fast DDS writes): each primitive aligned to its size relative to the
byte after the 4-byte encapsulation header, a string as uint32 length (with its NUL) +
bytes, a sequence as uint32 count + elements (aligned to their size when there are any).
Values are copied bit for bit; the bytes that align are zero here (Fast CDR leaves what its
buffer held), and Fast CDR's buffer may end in unused padding, which the tags leave out.
`tests/test_msgs.py` checks it against the generated class on messages of every shape.
"""
from __future__ import annotations

import functools
import math
import struct
from typing import Any, NamedTuple

import numpy as np

__all__ = ["status_from_cdr", "status_head", "status_to_cdr", "odometry_to_cdr",
           "status_odometry_cdr", "path_to_cdr", "StatusHead"]

_STAMP = struct.Struct("<iI")
_RAW_STAMP = struct.Struct("<II")          # as written: sec's low 32 bits
_U32 = struct.Struct("<I")
_TAIL_DOUBLES = struct.Struct("<3d3d3d6d")     # gamma_dot .. threshold
_TAIL = struct.Struct("<QQQ?")                 # rx, rx_rejected, odom_stale, saturated
_U8 = struct.Struct("<B")
_NS = 1_000_000_000


class StatusHead(NamedTuple):
    """The fixed-size head of a serialized VehicleStatus (see `status_head`)."""

    step: int
    tx: int
    echoes: int
    gamma: float
    pf_error: float
    position: tuple[float, float, float]
    orientation: tuple[float, float, float, float]    # w, x, y, z
    linear_velocity: tuple[float, float, float]
    vehicle: int


# after the 4-byte encapsulation and the 8-byte tag: step, tx, echoes, gamma, pf_error,
# position x y z, orientation x y z w, linear_velocity x y z, vehicle (every field aligned)
_STATUS_HEAD = struct.Struct("<qQQdd3d4d3di")


def status_head(data: bytes) -> StatusHead:
    """The head of a serialized VehicleStatus (step, counters, γ, PF error, pose, velocity,
    index), read in place without decoding the message: VehicleStatus.msg keeps these fields
    first, of fixed size, so they sit at fixed offsets of its little-endian CDR. ValueError
    for bytes that are not such a message."""
    _check_encoding(data, 12 + _STATUS_HEAD.size)
    v = _STATUS_HEAD.unpack_from(data, 12)
    return StatusHead(v[0], v[1], v[2], v[3], v[4], v[5:8], (v[11], v[8], v[9], v[10]),
                      v[12:15], v[15])


def _check_encoding(data: bytes, size: int) -> None:
    if len(data) < size or data[:2] != b"\x00\x01":
        raise ValueError("not a little-endian CDR VehicleStatus")


class _Body:
    """A cursor over the CDR body (the bytes after the encapsulation header)."""

    def __init__(self, data: bytes):
        _check_encoding(data, 4)
        self.view, self.pos = memoryview(data)[4:], 0

    def align(self, size: int) -> None:
        self.pos += -self.pos % size

    def unpack(self, layout: struct.Struct, align: int) -> tuple:
        self.align(align)
        values = layout.unpack_from(self.view, self.pos)
        self.pos += layout.size
        return values

    def string(self) -> str:
        (n,) = self.unpack(_U32, 4)
        text = bytes(self.view[self.pos:self.pos + max(0, n - 1)]).decode("utf-8")
        self.pos += n
        return text

    def sequence(self, code: str, size: int) -> tuple:
        (n,) = self.unpack(_U32, 4)
        if n == 0:
            return ()
        return self.unpack(_array(code, n), size)


@functools.lru_cache(maxsize=256)
def _array(code: str, n: int) -> struct.Struct:
    return struct.Struct(f"<{n}{code}")


def status_from_cdr(data: bytes, dt: float) -> tuple[str, dict[str, Any]]:
    """(name, fields) of a serialized VehicleStatus, t = step * dt; ValueError or
    struct.error for bytes that are not one."""
    step, tx, echoes, gamma, pf_error, position, orientation, velocity, vehicle = \
        status_head(data)
    body = _Body(data)
    body.pos = 8 + _STATUS_HEAD.size             # the tag and the head
    body.unpack(_STAMP, 4)                       # header.stamp: t comes from the step
    body.string()                                # header.frame_id
    name = body.string()
    d = body.unpack(_TAIL_DOUBLES, 8)
    (assumption,) = body.unpack(_U8, 1)
    neighbours = body.sequence("i", 4)
    estimates = body.sequence("d", 8)
    estimate_sequences = body.sequence("Q", 8)
    link_bounds = body.sequence("d", 8)
    link_sequences = body.sequence("Q", 8)
    link_assumptions = body.sequence("B", 1)
    offsets = body.sequence("d", 8)
    rx, rx_rejected, odom_stale, saturated = body.unpack(_TAIL, 8)
    return name, dict(
        step=step, t=step * dt, vehicle=vehicle, gamma=gamma, gamma_dot=d[0], v_tilde=d[1],
        omega_bar=d[2], position=np.array(position), desired=np.array(d[3:6]),
        orientation=np.array(orientation), linear_velocity=np.array(velocity),
        angular_velocity=np.array(d[6:9]), pf_error=pf_error, tracking_error=d[9],
        lyapunov=d[10], trigger_index=d[11], estimate_error=d[12], estimate_bound=d[13],
        threshold=d[14], estimate_assumption=assumption, neighbours=neighbours,
        estimates=estimates, estimate_sequences=estimate_sequences, link_bounds=link_bounds,
        link_sequences=link_sequences, link_assumptions=link_assumptions, tx=tx,
        echoes=echoes, rx=rx, rx_rejected=rx_rejected, saturated=bool(saturated),
        odom_stale=odom_stale,
        offset_estimates=offsets[0::2], offset_bounds=offsets[1::2])


_HEADER = b"\x00\x01\x00\x00"              # little-endian plain CDR
# the fields after the tag, as (struct code, alignment); "S" a string, "*x" a sequence of x
_FIELDS = (("q", 8), ("Q", 8), ("Q", 8), ("d", 8), ("d", 8), ("3d", 8), ("4d", 8), ("3d", 8),
           ("i", 4), ("2I", 4), ("S", 4), ("S", 4), ("15d", 8), ("B", 1), ("*i", 4),
           ("*d", 8), ("*Q", 8), ("*d", 8), ("*Q", 8), ("*B", 1), ("*d", 8), ("3Q", 8),
           ("?", 1))


@functools.lru_cache(maxsize=64)
def _layout(strings: tuple[int, ...], sequences: tuple[int, ...]) -> struct.Struct:
    """The Struct of a VehicleStatus body after the 4-byte header, its two strings of these
    byte lengths (NUL included) and its sequences of these lengths: the same message shape
    every step of a vehicle, so one pack writes it."""
    fmt, at, strings, sequences = ["<8x"], 8, list(strings), list(sequences)

    def put(code: str, size: int, align: int) -> None:
        nonlocal at
        pad = -at % align
        fmt.append(f"{pad}x{code}" if pad else code)
        at += pad + size

    for code, align in _FIELDS:
        if code == "S":
            put("I", 4, 4)
            n = strings.pop(0)
            put(f"{n}s", n, 1)
        elif code.startswith("*"):
            put("I", 4, 4)
            n, one = sequences.pop(0), struct.calcsize(code[1])
            if n:
                put(f"{n}{code[1]}", n * one, one)
        else:
            put(code, struct.calcsize(code), align)
    return struct.Struct("".join(fmt))


def _stamp(t: float) -> tuple[int, int]:
    """(sec, nanosec) of `t` rounded to the nanosecond, as `convert.time_msg`."""
    sec = math.floor(t)
    ns = round((t - sec) * 1e9)
    return (sec + 1, ns - _NS) if ns >= _NS else (sec, ns)


def status_to_cdr(status: Any, name: str, frame_id: str = "world") -> bytearray:
    """The little-endian CDR of `convert.status_to_msg(status, name, frame_id)` (its tag
    zero), as the middleware serializes it, written without the generated class."""
    if not math.isfinite(status.t):
        raise ValueError(f"cannot stamp a non-finite time {status.t!r}")
    w, x, y, z = (float(q) for q in status.orientation)
    sec, ns = _stamp(float(status.t))
    frame, label = frame_id.encode("utf-8") + b"\0", str(name).encode("utf-8") + b"\0"
    offsets = [v for pair in zip(status.offset_estimates, status.offset_bounds, strict=True)
               for v in pair]
    sequences = (status.neighbours, status.estimates, status.estimate_sequences,
                 status.link_bounds, status.link_sequences, status.link_assumptions, offsets)
    layout = _layout((len(frame), len(label)), tuple(len(q) for q in sequences))
    counted = [x for q in sequences for x in (len(q), *q)]
    return bytearray(_HEADER + layout.pack(
        int(status.step), int(status.tx), int(status.echoes), float(status.gamma),
        float(status.pf_error), *map(float, status.position), x, y, z, w,
        *map(float, status.linear_velocity), int(status.vehicle),
        sec & 0xFFFFFFFF, ns,                    # the middleware keeps sec's low 32 bits
        len(frame), frame, len(label), label,
        float(status.gamma_dot), float(status.v_tilde), float(status.omega_bar),
        *map(float, status.desired), *map(float, status.angular_velocity),
        float(status.tracking_error), float(status.lyapunov), float(status.trigger_index),
        float(status.estimate_error), float(status.estimate_bound), float(status.threshold),
        int(status.estimate_assumption), *counted,
        int(status.rx), int(status.rx_rejected), int(status.odom_stale),
        bool(status.saturated)))


_ZERO_COVARIANCE = (0.0,) * 36


@functools.lru_cache(maxsize=64)
def _odometry_layout(frame: int, child: int) -> struct.Struct:
    """An Odometry body with frame ids of these byte lengths (NUL included): stamp, the two
    strings, then pose (position, orientation x y z w, covariance) and twist (linear,
    angular, covariance), 8-byte aligned."""
    pad = -(12 + frame) % 4                  # the child's count aligned to 4
    end = 12 + frame + pad + 4 + child
    return struct.Struct(f"<3I{frame}s{pad}xI{child}s{-end % 8}x7d36d6d36d")


def odometry_to_cdr(status: Any, name: str, frame_id: str = "world") -> bytes:
    """The little-endian CDR of `convert.odometry_from_status(status, name, frame_id)`
    (covariances zero), written without the generated class (a vehicle sends one at its
    odometry period: making the message cost more than publishing it)."""
    if not math.isfinite(status.t):
        raise ValueError(f"cannot stamp a non-finite time {status.t!r}")
    sec, ns = _stamp(float(status.t))
    w, x, y, z = (float(q) for q in status.orientation)
    return _odometry((sec & 0xFFFFFFFF, ns), name, frame_id,
                     (*map(float, status.position), x, y, z, w),
                     (*map(float, status.linear_velocity), *map(float, status.angular_velocity)))


def status_odometry_cdr(data: bytes, name: str, frame_id: str = "world") -> bytes:
    """`odometry_to_cdr` of the status that a serialized VehicleStatus holds, read in place:
    its stamp, pose and velocities, bit for bit. The recorder writes a lockstep vehicle's
    odometry from its signed status (docs/design.md, D40). ValueError for bytes that are not
    one."""
    head = status_head(data)
    body = _Body(data)
    body.pos = 8 + _STATUS_HEAD.size             # the tag and the head
    try:
        sec, ns = body.unpack(_RAW_STAMP, 4)
        body.string()                            # header.frame_id
        body.string()                            # name
        d = body.unpack(_TAIL_DOUBLES, 8)        # gamma_dot .. threshold
    except (struct.error, UnicodeDecodeError) as e:
        raise ValueError(f"not a whole VehicleStatus: {e}") from None
    w, x, y, z = head.orientation
    return _odometry((sec, ns), name, frame_id, (*head.position, x, y, z, w),
                     (*head.linear_velocity, *d[6:9]))


def _odometry(stamp: tuple, name: str, frame_id: str, pose: tuple, twist: tuple) -> bytes:
    """stamp (sec's low 32 bits, ns); pose: position, orientation x y z w; twist: linear,
    angular."""
    frame, child = frame_id.encode("utf-8") + b"\0", f"{name}/base_link".encode("utf-8") + b"\0"
    return _HEADER + _odometry_layout(len(frame), len(child)).pack(
        *stamp, len(frame), frame, len(child), child, *pose, *_ZERO_COVARIANCE, *twist,
        *_ZERO_COVARIANCE)


_POSE = struct.Struct("<7d")                 # position x y z, orientation x y z w


def path_to_cdr(points: Any, t: float, frame_id: str = "world") -> bytes:
    """The little-endian CDR of `convert.path_msg(points, t, frame_id)`: (N, 3) points, every
    pose stamped `t`, orientation identity; written without the generated class (a vehicle
    sends one at its start: building 400 PoseStamped through it took ~3 ms of CPU a vehicle,
    a tenth of a second for a process of 32)."""
    pts = np.asarray(points, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"path_to_cdr expects an (N, 3) array of points, got shape {pts.shape}")
    if not math.isfinite(t):
        raise ValueError(f"cannot stamp a non-finite time {t!r}")
    sec, ns = _stamp(float(t))
    frame = frame_id.encode("utf-8") + b"\0"
    header = struct.pack(f"<iII{len(frame)}s", sec, ns, len(frame), frame)   # at 0, aligned
    out = bytearray(header)
    out += bytes(-len(out) % 4) + _U32.pack(len(pts))
    for x, y, z in pts.tolist():
        out += bytes(-len(out) % 4) + header
        out += bytes(-len(out) % 8) + _POSE.pack(x, y, z, 0.0, 0.0, 0.0, 1.0)
    return _HEADER + bytes(out)
