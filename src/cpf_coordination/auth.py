"""Message authentication of a run: keys, tags, and the replay rule (ROS-free).

Every coordination packet carries an HMAC-SHA256 tag, truncated to `TAG_BYTES`, over its wire
encoding with its sender's key; every control message a tag over its serialized fields with
the run key. A forger without the keys passes with probability 2^-64 per message. The threat
model, and what is not protected: README, "Security"; docs/interfaces.md, "Authentication".
"""
from __future__ import annotations

import hmac
import secrets
from dataclasses import dataclass, field

from .packets import Kind, Packet
from .wire import MAC_BYTES, encode

__all__ = ["TAG_BYTES", "KEY_BYTES", "REJECTION_REASONS", "KeySet", "tag", "verify", "packet_tag",
           "verify_packet", "ReplayWindow"]

TAG_BYTES = MAC_BYTES          # 8 bytes: 2^-64 forgery probability per message
KEY_BYTES = 32
# why a packet is refused, in the order the acceptance rule checks them (the relay, the
# recorder and the analysis count them so)
REJECTION_REASONS = ("malformed", "unknown_sender", "bad_mac", "replay", "stale")


def tag(key: bytes, data: bytes) -> bytes:
    """The truncated HMAC-SHA256 of `data`."""
    return hmac.digest(key, data, "sha256")[:TAG_BYTES]


def verify(key: bytes, data: bytes, mac: bytes) -> bool:
    """Whether `mac` is `data`'s tag (constant-time comparison)."""
    return hmac.compare_digest(tag(key, data), bytes(mac))


def packet_tag(key: bytes, packet: Packet, step: int) -> bytes:
    """The tag of a packet sent at lockstep step `step`, over its wire encoding."""
    return tag(key, encode(packet, step))


def verify_packet(key: bytes, packet: Packet, step: int, mac: bytes) -> bool:
    return hmac.compare_digest(packet_tag(key, packet, step), bytes(mac))


@dataclass(frozen=True)
class KeySet:
    """The keys of one run: the run key (control plane) and one packet key per vehicle."""

    run: bytes
    vehicles: dict[str, bytes]

    @classmethod
    def generate(cls, names) -> KeySet:
        """Fresh keys from the operating system's random source."""
        return cls(secrets.token_bytes(KEY_BYTES),
                   {name: secrets.token_bytes(KEY_BYTES) for name in names})

    def sender_key(self, name: str) -> bytes | None:
        return self.vehicles.get(name)


@dataclass
class ReplayWindow:
    """The replay rule of a receiver: per sender, DATA sequences strictly increase; an ECHO is
    accepted once per (echo sender, addressee, acknowledged sequence)."""

    last_data: dict[int, int] = field(default_factory=dict)
    echoes: set[tuple[int, int, int]] = field(default_factory=set)

    def fresh(self, p: Packet) -> bool:
        """Whether `p` was not seen before; records it if so."""
        if p.kind is Kind.DATA:
            if p.sequence <= self.last_data.get(p.sender, 0):
                return False
            self.last_data[p.sender] = p.sequence
            return True
        key = (p.sender, p.receiver, p.sequence)
        if key in self.echoes:
            return False
        self.echoes.add(key)
        return True
