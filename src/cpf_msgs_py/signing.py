"""Signed messages on the wire: the tag sits in each message's first field, `uint8[8] mac`.

Control messages (Step, Ack, Delivery, VehicleStatus, RunControl, RelayStats, Scenario) carry
the run key's tag over their serialized fields after `mac` (CDR bytes 12 onwards, after the
4-byte encapsulation header and the 8 tag bytes; trailing zero bytes left out, since the
middleware pads a payload to a multiple of 4), so a node verifies the raw bytes it takes
before it decodes them. Coordination packets carry their sender's tag over the wire encoding
(`cpf_coordination.wire`), end to end. docs/interfaces.md, "Authentication".
"""
from __future__ import annotations

from cpf_coordination.auth import packet_tag, tag, verify, verify_packet
from cpf_coordination.packets import Packet
from cpf_coordination.wire import WireError

__all__ = ["MAC_SLICE", "sign", "is_signed", "open_signed", "sign_packet",
           "packet_is_authentic"]

MAC_SLICE = slice(4, 12)      # where the tag sits in a serialized message
_BODY = 12


def sign(msg, key: bytes) -> bytes:
    """`msg` serialized, with the run key's tag in place: publish these bytes."""
    from rclpy.serialization import serialize_message  # lazy: no ROS at import

    data = bytearray(serialize_message(msg))
    data[MAC_SLICE] = tag(key, _signed_part(data))
    return bytes(data)


def _signed_part(data) -> bytes:
    """What the tag covers: the fields after it, without the transport's zero padding (two
    serializations of one type that differ only by trailing zeros decode to one message)."""
    return bytes(data[_BODY:]).rstrip(b"\0")


def is_signed(data: bytes, key: bytes) -> bool:
    """Whether the serialized message `data` carries `key`'s tag."""
    return len(data) >= _BODY and verify(key, _signed_part(data), data[MAC_SLICE])


def open_signed(data: bytes, cls, key: bytes):
    """The message of type `cls` in the signed bytes `data`, or None when its tag does not
    verify (forged or altered) or the bytes are not such a message."""
    from rclpy.serialization import deserialize_message  # lazy: no ROS at import

    if not is_signed(data, key):
        return None
    try:
        return deserialize_message(data, cls)
    except Exception:       # a tag that verifies on bytes that do not decode: refuse them too
        return None


def sign_packet(msg, packet: Packet, key: bytes) -> None:
    """Put the sender's tag of `packet` (sent at `msg.step`) into the message `msg`."""
    msg.mac = list(packet_tag(key, packet, int(msg.step)))


def packet_is_authentic(msg, packet: Packet, key: bytes | None) -> bool:
    """Whether the message's tag is its sender's tag of `packet` (False without a key)."""
    if key is None:
        return False
    try:
        return verify_packet(key, packet, int(msg.step), bytes(msg.mac))
    except WireError:            # a packet with no wire form was never signed
        return False
