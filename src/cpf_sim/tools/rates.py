"""The arithmetic of `cpf topic hz`, `cpf topic bw` and `cpf bag play`, free of ROS.

Each class is fed plain numbers (times in integer nanoseconds or float seconds, sizes in
bytes); the verbs only feed them from subscriptions and clocks. `RateWindow` is ros2cli's
ROSTopicHz (inter-arrival statistics, one report per second of the measuring clock),
`BandwidthWindow` its ROSTopicBandwidth (bytes over the last N messages), `PlaybackClock`
recorded time <-> wall time for bag playback at a rate factor.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

__all__ = ["HzStats", "RateWindow", "format_hz", "BwStats", "BandwidthWindow", "format_bw",
           "PlaybackClock", "NS"]

NS = 1_000_000_000


@dataclass(frozen=True)
class HzStats:
    """One report of `cpf topic hz`."""

    rate: float        # messages per second (1 / mean interval)
    min_s: float       # shortest interval, s
    max_s: float       # longest interval, s
    std_dev_s: float   # population standard deviation of the intervals, s
    window: int        # number of intervals the statistics are over


def format_hz(s: HzStats) -> str:
    """The two lines `ros2 topic hz` prints for one report."""
    return (f"average rate: {s.rate:.3f}\n"
            f"\tmin: {s.min_s:.3f}s max: {s.max_s:.3f}s std dev: {s.std_dev_s:.5f}s "
            f"window: {s.window}")


class RateWindow:
    """Inter-arrival statistics of one topic, as ros2cli's ROSTopicHz computes them.

    `add(t_ns)` is called with the measuring clock's time at each received message.
    A time of 0 (a ROS clock before the first /clock message) is ignored, and a time
    earlier than the previous message's (the clock was reset, e.g. a looping bag) restarts
    the statistics. At most `window_size` intervals are kept (oldest dropped first).
    """

    def __init__(self, window_size: int = 10000):
        if window_size <= 0:
            raise ValueError("window size must be a positive integer")
        self.window_size = window_size
        self.intervals: deque[int] = deque(maxlen=window_size)
        self.last_ns: int | None = None       # time of the latest message
        self.last_printed_ns = 0               # message time of the last report (0: none yet)

    def add(self, t_ns: int) -> None:
        t_ns = int(t_ns)
        if t_ns == 0:
            if self.intervals:
                self.reset()
            return
        if self.last_ns is None or t_ns < self.last_ns:
            if self.last_ns is not None:
                self.reset()
            self.last_ns = t_ns
            return
        self.intervals.append(t_ns - self.last_ns)
        self.last_ns = t_ns

    def reset(self) -> None:
        self.intervals.clear()
        self.last_ns = None
        self.last_printed_ns = 0

    def stats(self) -> HzStats | None:
        """Statistics over the intervals in the window (None before the second message)."""
        n = len(self.intervals)
        if n == 0:
            return None
        mean = sum(self.intervals) / n
        var = sum((x - mean) ** 2 for x in self.intervals) / n
        return HzStats(rate=NS / mean if mean > 0 else 0.0, min_s=min(self.intervals) / NS,
                       max_s=max(self.intervals) / NS, std_dev_s=math.sqrt(var) / NS,
                       window=n)

    def report(self) -> HzStats | None:
        """The statistics when a report is due, else None.

        ros2cli's rule: nothing until there is an interval; the first time there is one,
        remember the latest message time and wait; then report whenever the latest message
        is at least one second (of the measuring clock) after the last report's.
        """
        if not self.intervals:
            return None
        if self.last_printed_ns == 0:
            self.last_printed_ns = self.last_ns
            return None
        if self.last_ns < self.last_printed_ns + NS:
            return None
        self.last_printed_ns = self.last_ns
        return self.stats()


@dataclass(frozen=True)
class BwStats:
    """One report of `cpf topic bw`."""

    bytes_per_s: float
    mean: float
    min: int
    max: int
    count: int


def format_bw(s: BwStats) -> str:
    """The two lines `ros2 topic bw` prints for one report (unit chosen by the rate)."""
    if s.bytes_per_s < 1000:
        scale, unit = 1.0, "B"
    elif s.bytes_per_s < 1_000_000:
        scale, unit = 1000.0, "KB"
    else:
        scale, unit = 1_000_000.0, "MB"
    bw, mean, lo, hi = (f"{v / scale:.2f} {unit}" for v in (s.bytes_per_s, s.mean, s.min, s.max))
    return f"{bw}/s from {s.count} messages\n\tMessage size mean: {mean} min: {lo} max: {hi}"


class BandwidthWindow:
    """Received bytes over the last `window_size` messages, as ros2cli's ROSTopicBandwidth.

    `add(t_s, size)` at each message (t_s: monotonic wall seconds); `stats(now_s)` divides
    the bytes in the window by the time from its first message to `now_s`.
    """

    def __init__(self, window_size: int = 100):
        if window_size <= 0:
            raise ValueError("window size must be a positive integer")
        self.window_size = window_size
        self.samples: deque[tuple[float, int]] = deque(maxlen=window_size)

    def add(self, t_s: float, size: int) -> None:
        self.samples.append((float(t_s), int(size)))

    def stats(self, now_s: float) -> BwStats | None:
        n = len(self.samples)
        if n < 2:
            return None
        elapsed = now_s - self.samples[0][0]
        if elapsed <= 0:
            return None
        sizes = [s for _, s in self.samples]
        total = sum(sizes)
        return BwStats(bytes_per_s=total / elapsed, mean=total / n, min=min(sizes),
                       max=max(sizes), count=n)


class PlaybackClock:
    """Recorded time (ns) <-> wall time (s) of a playback at `rate` × real time.

    Recorded time `start_ns` plays at wall time `wall_start`; a message logged at `t_ns` is
    due at wall_start + (t_ns - start_ns) / rate / 1e9; at wall time w the playback stands
    at recorded time start_ns + (w - wall_start) × rate × 1e9 (what `--clock` publishes).
    """

    def __init__(self, start_ns: int, rate: float = 1.0, wall_start: float = 0.0):
        if not rate > 0:
            raise ValueError("rate must be > 0")
        self.start_ns, self.rate, self.wall_start = int(start_ns), float(rate), float(wall_start)

    def due(self, t_ns: int) -> float:
        return self.wall_start + (int(t_ns) - self.start_ns) / NS / self.rate

    def now_ns(self, wall: float) -> int:
        return self.start_ns + round((wall - self.wall_start) * self.rate * NS)

    @staticmethod
    def tick_period(hz: float) -> float:
        """Wall seconds between two /clock messages published at `hz`."""
        if not hz > 0:
            raise ValueError("clock frequency must be > 0")
        return 1.0 / hz
