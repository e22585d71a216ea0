"""cpf_msgs/StatusBatch as raw CDR, without the generated class: `batch_to_cdr(pieces)`
writes one (each piece a vehicle's sealed VehicleStatus, as bytes), and `batch_pieces(data)`
reads the pieces back, in place.

Why: a lockstep vehicle process writes one StatusBatch a step for all its vehicles in place
of one VehicleStatus each (docs/design.md D39). The layout is StatusBatch.msg's under plain
little-endian CDR: the 4-byte encapsulation header, `sizes` as uint32 count + uint32s, then
`data` as uint32 length + bytes (every field lands 4-aligned). The pieces are copied as they
are, so each still carries its own vehicle's tag. `tests/test_msgs.py` checks both against
the generated class.
"""
from __future__ import annotations

import struct

from .status_cdr import status_head

__all__ = ["batch_to_cdr", "batch_pieces", "batch_statuses"]

_HEADER = b"\x00\x01\x00\x00"
_U32 = struct.Struct("<I")


def batch_to_cdr(pieces: list[bytes]) -> bytes:
    """The CDR of a StatusBatch holding `pieces` in this order."""
    sizes = [len(p) for p in pieces]
    return b"".join([_HEADER, struct.pack(f"<{len(sizes) + 1}I", len(sizes), *sizes),
                     _U32.pack(sum(sizes)), *pieces])


def batch_pieces(data: bytes, most: int) -> list[bytes]:
    """The pieces of a serialized StatusBatch of at most `most` pieces; ValueError for bytes
    that are not one (another encoding, more pieces, sizes that do not add up to its data,
    or a message cut short)."""
    if len(data) < 12 or data[:2] != _HEADER[:2]:
        raise ValueError("not a little-endian CDR StatusBatch")
    (count,) = _U32.unpack_from(data, 4)
    if count > most:
        raise ValueError(f"{count} statuses in one batch, more than {most}")
    start = 8 + 4 * count
    if len(data) < start + 4:
        raise ValueError("a StatusBatch cut short")
    sizes = struct.unpack_from(f"<{count}I", data, 8)
    (length,) = _U32.unpack_from(data, start)
    pos = start + 4
    if length != sum(sizes) or len(data) < pos + length:
        raise ValueError("a StatusBatch whose sizes are not its data")
    out = []
    for size in sizes:
        out.append(data[pos:pos + size])
        pos += size
    return out


def batch_statuses(data: bytes, vehicles: int) -> list[tuple[int, bytes]]:
    """(the vehicle index its head names, the piece) of each piece of a StatusBatch of a run
    of `vehicles`, the index -1 for a piece that names none or is no status; ValueError for
    bytes that are no StatusBatch (`batch_pieces`)."""
    out = []
    for piece in batch_pieces(data, vehicles):
        try:
            i = status_head(piece).vehicle
        except ValueError:
            i = -1
        out.append((i if 0 <= i < vehicles else -1, piece))
    return out
