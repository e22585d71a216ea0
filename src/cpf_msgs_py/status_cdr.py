"""A serialized cpf_msgs/VehicleStatus read straight from its little-endian CDR, without the
generated message class: `status_from_cdr(data, dt)` -> (name, the fields of
`cpf_vehicle.status.VehicleStatus`), equal to `status_fields(deserialize_message(...), dt)`.

Why: rebuilding a run reads every status of every step (32 vehicles x 400 steps = 12 800),
and the generated class's constructor and field setters took ~2/3 of the run folder's
analysis. The layout is VehicleStatus.msg's field order under plain CDR (XCDR1, which
Fast DDS writes): each primitive aligned to its size relative to the byte after the 4-byte
encapsulation header, a string as uint32 length (with its NUL) + bytes, a sequence as uint32
count + elements (aligned to their size when there are any). Values are copied bit for bit.
`tests/test_msgs.py` checks it against the generated class on messages of every shape.
"""
from __future__ import annotations

import functools
import struct
from typing import Any

import numpy as np

__all__ = ["status_from_cdr"]

_HEAD = struct.Struct("<8xqQQdd3d4d3di")       # mac .. vehicle, at offset 0 of the body
_STAMP = struct.Struct("<iI")
_U32 = struct.Struct("<I")
_TAIL_DOUBLES = struct.Struct("<3d3d3d6d")     # gamma_dot .. threshold
_TAIL = struct.Struct("<QQ?")                  # rx, rx_rejected, saturated
_U8 = struct.Struct("<B")


class _Body:
    """A cursor over the CDR body (the bytes after the encapsulation header)."""

    def __init__(self, data: bytes):
        if len(data) < 4 or data[:2] != b"\x00\x01":
            raise ValueError("not a little-endian CDR VehicleStatus")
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
    body = _Body(data)
    step, tx, echoes, gamma, pf_error, *h, vehicle = body.unpack(_HEAD, 8)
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
    rx, rx_rejected, saturated = body.unpack(_TAIL, 8)
    return name, dict(
        step=step, t=step * dt, vehicle=vehicle, gamma=gamma, gamma_dot=d[0], v_tilde=d[1],
        omega_bar=d[2], position=np.array(h[0:3]), desired=np.array(d[3:6]),
        orientation=np.array((h[6], h[3], h[4], h[5])), linear_velocity=np.array(h[7:10]),
        angular_velocity=np.array(d[6:9]), pf_error=pf_error, tracking_error=d[9],
        lyapunov=d[10], trigger_index=d[11], estimate_error=d[12], estimate_bound=d[13],
        threshold=d[14], estimate_assumption=assumption, neighbours=neighbours,
        estimates=estimates, estimate_sequences=estimate_sequences, link_bounds=link_bounds,
        link_sequences=link_sequences, link_assumptions=link_assumptions, tx=tx,
        echoes=echoes, rx=rx, rx_rejected=rx_rejected, saturated=bool(saturated))
