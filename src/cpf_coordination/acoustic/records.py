"""What became of each frame at each of its addressees: the rows of a run folder's frames.csv.

The relay publishes them (cpf_msgs/FrameLog) and the in-process runner collects them, from the
same channel code, so both modes write the same frames.csv (docs/acoustic.md, "In the run
folder").
"""
from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

__all__ = ["Outcome", "FrameRecord"]


class Outcome(IntEnum):
    """The fate of a frame at one addressee (the first cause that applies, in this order)."""

    DELIVERED = 0
    COLLISION = 1       # another transmitter's frame overlapped it at the receiver
    HALF_DUPLEX = 2     # the receiver was transmitting while it arrived
    RANGE = 3           # beyond the hard maximum range: it never arrives
    SNR = 4             # lost to bit errors at its SNR (frame error rate)
    BURST = 5           # lost by the Gilbert-Elliott burst channel
    QUEUE_DROP = 6      # replaced in the sender's queue by a newer frame: never sent

    @property
    def label(self) -> str:
        return self.name.lower()


@dataclass(frozen=True)
class FrameRecord:
    """One frame and one addressee. Times in s; NaN where it does not apply (t_send and
    mac_wait: never sent; t_arrive: never arrived; distance: never propagated)."""

    sender: int
    receiver: int
    kind: int           # packets.Kind
    sequence: int
    step: int           # the step the packet was sent at (queued at t = step * dt)
    t_send: float       # start of the transmission
    t_arrive: float     # end of the reception (t_send + distance / c + duration)
    distance: float     # sender at t_send to receiver at the arrival (m)
    duration: float     # airtime (s)
    mac_wait: float     # time ready but held by the MAC: backoff or TDMA slot wait (s)
    outcome: int        # Outcome
    decided: int        # the step whose close decided it (delivery at decided + 1)
