"""The coordination packet, transport-agnostic (the ROS message mirrors it field for field)."""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import IntEnum

BROADCAST = -1  # receiver id of a packet addressed to every neighbour (no-delay protocol)


class Kind(IntEnum):
    """What a packet is: the sender's state (DATA) or a delay echo (ECHO)."""

    DATA = 0  # the sender's coordination state, sent on a trigger event
    ECHO = 1  # the receiver's acknowledgement carrying the measured delay (delayed protocol)


# slotted, not frozen: made twice per vehicle and step and read within it, its values copied
# into the packets it gives (docs/design.md D34)
@dataclass(slots=True)
class CoordinationState:
    """An agent's generalized coordination state and its commanded-rate components (D2): what
    a DATA packet carries."""

    gamma: float
    gamma_dot: float
    v_r: float
    v_tilde: float
    omega_bar: float


@dataclass(frozen=True)
class Packet:
    """One transmission.

    stamp      send time t_k on the sender's clock (`clocks.Clock`; t_k = step dt when that
               clock is true time)
    sender     index of the sending agent; receiver: index of the addressee or BROADCAST
    sequence   DATA: the sender's transmission counter (strictly increasing per sender);
               ECHO: the sequence number of the DATA packet being acknowledged
    gamma, gamma_dot, v_r, v_tilde, omega_bar
               the sender's coordination state and commanded-rate components at t_k (D2)
    echoed_delay  ECHO only: tau_k = receive time - stamp of the acknowledged DATA packet
    data_stamp    ECHO only: stamp t_k of the acknowledged DATA packet
    clocked       the sender's clock is not true time: `stamp` travels with the packet (the
                  wire carries it and, for an ECHO, `received_at` and `handshake`)
    received_at   ECHO only: when the DATA was received, on the echoer's clock
    handshake     ECHO only: the echoer held no offset estimate of the sender yet, so it
                  scheduled no switch (neither side installs that DATA)
    stamped       the modems stamp this frame (offsets estimated over the acoustic channel):
                  it carries `sent_at`, and an ECHO `data_sent_at`; its `received_at` is the
                  DATA's reception stamp (docs/coordination.md, "Stamps where a modem takes
                  them")
    sent_at       when the frame's transmission began, on the sender's clock: written by the
                  sender's modem as the frame leaves (one-step), 0 before; not part of the
                  packet's identity (equality), which is the packet as its sender made it
    data_sent_at  stamped ECHO only: the acknowledged DATA's `sent_at`
    modem_at      never on the wire: when this agent's modem received the frame (the start
                  of its reception, on this agent's clock), NaN when no modem stamped it
    """

    stamp: float
    sender: int
    receiver: int
    sequence: int
    kind: Kind
    gamma: float = 0.0
    gamma_dot: float = 0.0
    v_r: float = 0.0
    v_tilde: float = 0.0
    omega_bar: float = 0.0
    echoed_delay: float = 0.0
    data_stamp: float = 0.0
    clocked: bool = False
    received_at: float = 0.0
    handshake: bool = False
    stamped: bool = False
    sent_at: float = field(default=0.0, compare=False)
    data_sent_at: float = 0.0
    modem_at: float = field(default=math.nan, compare=False)

    def is_finite(self) -> bool:
        return all(math.isfinite(v) for v in (self.stamp, self.gamma, self.gamma_dot, self.v_r,
                                              self.v_tilde, self.omega_bar, self.echoed_delay,
                                              self.data_stamp, self.received_at, self.sent_at,
                                              self.data_sent_at))

    def order_key(self) -> tuple[int, int, int]:
        """The fixed order in which a step's inbox is applied: (sender, kind, sequence)."""
        return (self.sender, int(self.kind), self.sequence)
