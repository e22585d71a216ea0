"""The player of `cpf bag play`: publishers with the recorded QoS, the timing, /clock.

* QoS as rosbag2's player chooses it (`qos_for_playback`): when every publisher recorded on
  the topic offered the same profile, that profile (reliable / transient local where
  recorded, lifespan, deadline, liveliness) with keep_last history; otherwise rosbag2's
  default (reliable, volatile), with a warning. cpf keeps 100 messages of history where
  rosbag2 keeps 10, so that a slow reliable subscriber does not lose messages at high rates.
* At the end it waits (up to 5 s) until reliable subscribers acknowledged every message.
"""
from __future__ import annotations

import time

from rclpy.duration import Duration
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
)
from rosgraph_msgs.msg import Clock

from cpf_msgs_py import topics
from cpf_msgs_py.yaml_dump import MessageTypeError, get_message_class
from cpf_sim.recording.info import TopicInfo

from .. import VerbError, warn
from ..graph import GraphNode
from ..rates import NS, PlaybackClock
from .playback import Playback

__all__ = ["Player", "qos_for_playback", "message_classes"]

PLAY_HISTORY_DEPTH = 100
ACK_TIMEOUT_S = 5.0
_INFINITE_NS = 2**63 - 1
#: reliable: matches both best-effort (rclpy's, rclcpp's TimeSource) and reliable /clock
#: subscriptions (the run's nodes)
CLOCK_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)
_RELIABILITY = {"reliable": ReliabilityPolicy.RELIABLE,
                "best_effort": ReliabilityPolicy.BEST_EFFORT}
_DURABILITY = {"transient_local": DurabilityPolicy.TRANSIENT_LOCAL,
               "volatile": DurabilityPolicy.VOLATILE}
_LIVELINESS = {"automatic": LivelinessPolicy.AUTOMATIC,
               "manual_by_topic": LivelinessPolicy.MANUAL_BY_TOPIC}


def _duration_from(d: dict | None) -> Duration | None:
    """{sec, nsec} -> rclpy Duration, or None for rmw's 'infinite' / unset (leave default)."""
    if not d:
        return None
    ns = int(d.get("sec", 0)) * NS + int(d.get("nsec", 0))
    if ns <= 0 or ns >= _INFINITE_NS:
        return None
    return Duration(nanoseconds=ns)


def qos_for_playback(topic: str, profiles: list[dict]) -> QoSProfile:
    """rosbag2's Rosbag2QoS::adapt_offer_to_recorded_offers: the recorded profile when all
    publishers offered the same, else the default (reliable, volatile), keep_last history."""
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=PLAY_HISTORY_DEPTH,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.VOLATILE)
    if not profiles:
        return qos
    first = profiles[0]
    if any(p != first for p in profiles[1:]):
        warn(f"WARNING: topic {topic} was recorded with different QoS profiles from its "
             f"publishers; playing it with the default profile (reliable, volatile)")
        return qos
    for key, policies in (("reliability", _RELIABILITY), ("durability", _DURABILITY),
                          ("liveliness", _LIVELINESS)):
        policy = policies.get(str(first.get(key)))
        if policy is not None:
            setattr(qos, key, policy)
    for key in ("deadline", "lifespan", "liveliness_lease_duration"):
        value = _duration_from(first.get(key))
        if value is not None:
            setattr(qos, key, value)
    return qos


def message_classes(chosen: list[TopicInfo], *, strict: bool) -> dict:
    """topic -> generated class, for the topics whose type is installed. A topic whose type
    is not is skipped with a warning, or a VerbError when `strict` (named in --topics)."""
    classes = {}
    for t in chosen:
        try:
            if not t.type:
                raise MessageTypeError(f"the recording names no type for {t.name}")
            classes[t.name] = get_message_class(t.type)
        except MessageTypeError as e:
            if strict:
                raise VerbError(f"cannot play {t.name}: {e}") from None
            warn(f"WARNING: skipping {t.name}: {e}")
    return classes


class Player:
    """Publishes a playback's messages with the recorded timing at `rate` x real time, and
    /clock at `clock_hz` (None: no /clock) with the playback's position."""

    def __init__(self, graph: GraphNode, playback: Playback, classes: dict, *, rate: float,
                 clock_hz: float | None):
        node = graph.node
        self.playback, self.rate = playback, rate
        self.publishers = {t.name: node.create_publisher(
            classes[t.name], t.name, qos_for_playback(t.name, t.offered_qos_profiles))
            for t in playback.topics}
        self.clock_publisher = None
        self.tick_period = None
        if clock_hz is not None:
            self.clock_publisher = node.create_publisher(Clock, topics.CLOCK, CLOCK_QOS)
            self.tick_period = PlaybackClock.tick_period(clock_hz)
        self.published = 0
        self._timeline: PlaybackClock | None = None     # of the pass being played
        self._next_tick: float | None = None            # wall time of the next /clock

    def play(self, *, loop: bool, delay: float) -> float:
        """Play the window once (`loop`: again and again, until Ctrl-C), each pass after
        `delay` s; returns the wall seconds it took."""
        started = time.monotonic()
        while True:
            if delay > 0:
                time.sleep(delay)
            self._play_once()
            if not loop:
                return time.monotonic() - started

    def wait_for_acks(self) -> None:
        """Until every reliable subscriber acknowledged every message (at most 5 s each)."""
        pubs = list(self.publishers.values())
        if self.clock_publisher is not None:
            pubs.append(self.clock_publisher)
        for pub in pubs:
            pub.wait_for_all_acked(Duration(seconds=ACK_TIMEOUT_S))

    def _play_once(self) -> None:
        pb = self.playback
        self._timeline = PlaybackClock(pb.begin_ns, self.rate, time.monotonic())
        self._next_tick = None
        if self.clock_publisher is not None:
            self._publish_clock(pb.begin_ns)
            self._next_tick = self._timeline.wall_start + self.tick_period
        for topic, _type, t_ns, data in pb.bag.messages(list(self.publishers)):
            if t_ns < pb.begin_ns:
                continue
            if pb.until_ns is not None and t_ns > pb.until_ns:
                break
            self._wait_until(self._timeline.due(t_ns))
            self.publishers[topic].publish(data)
            self.published += 1
        if self.clock_publisher is not None:
            self._wait_until(self._timeline.due(pb.last_ns))
            self._publish_clock(pb.last_ns)

    def _wait_until(self, due: float) -> None:
        """Sleep until wall time `due`, publishing the /clock ticks that fall before it."""
        while True:
            now = time.monotonic()
            if self._next_tick is not None and now >= self._next_tick:
                self._tick(now)
                continue
            if now >= due:
                return
            wake = due if self._next_tick is None else min(due, self._next_tick)
            time.sleep(max(0.0, wake - now))

    def _tick(self, now: float) -> None:
        """One /clock message: the playback's position, within the window."""
        pb = self.playback
        self._publish_clock(min(max(self._timeline.now_ns(now), pb.begin_ns), pb.last_ns))
        self._next_tick += self.tick_period
        if self._next_tick < now:         # fell behind: do not burst
            self._next_tick = now + self.tick_period

    def _publish_clock(self, t_ns: int) -> None:
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = divmod(int(t_ns), NS)
        self.clock_publisher.publish(msg)
