"""What `cpf bag play` plays: the recording, its topics and the window of recorded time
(ROS-free; the verb and the player both use it)."""
from __future__ import annotations

from dataclasses import dataclass

from cpf_sim.recording.info import BagInfo, TopicInfo
from cpf_sim.recording.reader import Bag

from .. import VerbError
from ..rates import NS

__all__ = ["Playback"]


@dataclass(frozen=True)
class Playback:
    """What to play: the recording, its topics and the window of recorded (log) time."""

    bag: Bag
    topics: list[TopicInfo]
    begin_ns: int                 # the first recorded time played
    until_ns: int | None          # messages after it are not played (None: to the end)
    last_ns: int                  # the window's end: where /clock stops

    @classmethod
    def of(cls, bag: Bag, info: BagInfo, chosen: list[TopicInfo], *, start_offset: float,
           duration: float | None) -> Playback:
        """The window --start-offset / --playback-duration select; VerbError past the end."""
        begin_ns = info.start_ns + round(start_offset * NS)
        if info.message_count and begin_ns > info.end_ns:
            raise VerbError(f"--start-offset {start_offset:g} s is past the end of the "
                            f"recording (duration {info.duration_ns / NS:.3f} s)")
        until_ns = None if duration is None else begin_ns + round(duration * NS)
        last_ns = info.end_ns if until_ns is None else min(info.end_ns, until_ns)
        return cls(bag, chosen, begin_ns, until_ns, last_ns)

    def describe(self, *, rate: float, clock_hz: float | None, loop: bool) -> str:
        """The 'Playing <bag>: N messages on K topics, ...' line."""
        total = sum(t.count for t in self.topics)
        n = len(self.topics)
        return (f"Playing {self.bag.path}: {total} messages on {n} topic"
                f"{'s' if n != 1 else ''}, {(self.last_ns - self.begin_ns) / NS:.3f} s of "
                f"recording at rate {rate:g}"
                + (f", /clock at {clock_hz:g} Hz" if clock_hz is not None else "")
                + (", looping" if loop else ""))
