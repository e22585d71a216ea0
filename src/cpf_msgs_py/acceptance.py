"""The one acceptance rule of coordination packets, for the relay, the recorder and the
analysis of a recording: a packet on vehicle v's topic must decode, name v as its sender, carry
v's tag (when the keys are known), be new (the replay rule) and, for the relay, belong to the
step being closed. Refused packets are counted by reason, never forwarded or counted as sent.
"""
from __future__ import annotations

from cpf_coordination.auth import REJECTION_REASONS as REASONS
from cpf_coordination.auth import KeySet, ReplayWindow
from cpf_coordination.packets import Packet
from cpf_coordination.wire import encode

from .convert import msg_to_packet
from .signing import packet_is_authentic

__all__ = ["REASONS", "PacketAcceptance"]


class PacketAcceptance:
    """The rule, with its replay window: `refusal` records what it accepts."""

    def __init__(self, names: list[str], dt: float, keys: KeySet | None = None):
        self.names, self.dt, self.keys = list(names), dt, keys
        self.replay = ReplayWindow()

    def refusal(self, vehicle: str, msg, step: int | None = None) -> tuple[str, Packet | None]:
        """('', packet) for an accepted message on `vehicle`'s packets topic, else (reason,
        None). `step`: the only step packets may be sent at (the relay's open step)."""
        try:
            p = msg_to_packet(msg, self.dt)
            encode(p, msg.step)         # no wire form (an id or a sequence out of range):
        except (ValueError, TypeError):  # never signed by anyone
            return "malformed", None
        if p.sender != self.names.index(vehicle):
            return "unknown_sender", None
        if self.keys is not None and not packet_is_authentic(msg, p, self.keys.sender_key(vehicle)):
            return "bad_mac", None
        if not self.replay.fresh(p):
            return "replay", None
        if step is not None and msg.step != step:
            return "stale", None
        return "", p
