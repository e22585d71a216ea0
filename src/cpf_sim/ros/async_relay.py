"""The relay of an async run (`--clock async`): each packet forwarded once its link's delay
has elapsed in ROS time.

A packet that passes the packets' acceptance rule (its sender's tag, the replay rule) is
scheduled on each link it goes over with the scenario's own delay and loss draws
(`LinkModel.draw`, each direction's seeded generator, in the order the sender sent), and
published in a Delivery to its receiver at the first tick of the relay's timer at or after
the ROS time it arrived plus that delay. Nothing waits for a step: the vehicles' statuses only
tell the clock how far each has come (`last_step`). The acoustic channel needs every
vehicle's position at one instant, which an async run does not have: it is refused at launch.
"""
from __future__ import annotations

import heapq
import itertools
import time
from collections import defaultdict

from cpf_msgs.msg import CoordinationPacket, Delivery, RelayStats, VehicleStatus
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from cpf_coordination.links import RelayCounters
from cpf_coordination.packets import BROADCAST
from cpf_msgs_py import topics
from cpf_msgs_py.acceptance import REASONS
from cpf_msgs_py.convert import time_msg
from cpf_msgs_py.signing import BASE
from cpf_msgs_py.status_cdr import status_head

from .participant import ReadinessGate, Requirement, RunEnd
from .relay import open_relay_endpoints, open_relay_node, open_status_readers
from .runtime import Process

__all__ = ["AsyncRelayNode", "make_async_relay", "steady_clock", "TICKS_PER_STEP"]

TICKS_PER_STEP = 5     # the relay's timer (and /clock) tick this many times per step
STATS_PERIOD_S = 0.5   # wall time between two RelayStats, when a counter changed


class AsyncRelayNode(Node):
    """The medium between the vehicles of an async run, on ROS time."""

    def __init__(self):
        super().__init__("relay", start_parameter_services=False)
        scenario = open_relay_node(self)
        self.graph = scenario.graph
        self.links = scenario.relay().links        # the launcher refused the acoustic channel
        self.counters = RelayCounters()
        self.queue: list = []                      # (due ns, order, receiver, message)
        self.order = itertools.count()
        self.sequence = dict.fromkeys(self.names, -1)     # each inbox's last Delivery number
        self.last_status = dict.fromkeys(self.names, -1)  # each vehicle's last step reported
        self.sent = dict.fromkeys(self.names, 0)          # its DATA packets so far
        self.heard: dict[str, float] = {}          # wall time of its last status
        self.started: float | None = None          # wall time of the first status
        self.last_stats = None

        open_relay_endpoints(self)
        open_status_readers(self)
        self.create_timer(self.dt / TICKS_PER_STEP, self.forward)   # on ROS time
        self.create_timer(STATS_PERIOD_S, self.publish_stats, clock=steady_clock())

    def needed(self) -> list[Requirement]:
        out = [Requirement(f"{topics.inbox_topic(n)} readers", p.get_subscription_count,
                           self.readers) for n, p in self.inbox_pubs.items()]
        # the recorder reads the stats (the clock reads the relay itself)
        out.append(Requirement(f"{topics.RELAY_STATS} readers",
                               self.stats_pub.get_subscription_count, self.readers - 1))
        out += [Requirement(f"{s.topic_name} writer", s.get_publisher_count, 1)
                for s in self.packet_subs + self.status_subs]
        return out

    def now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    def on_packet(self, vehicle: str, msg: CoordinationPacket) -> None:
        reason, p = self.acceptance.refusal(vehicle, msg)
        if reason:
            self.rejected[reason] += 1
            return
        self.counters.received += 1
        neighbours = self.graph.neighbours(p.sender)
        receivers = neighbours if p.receiver == BROADCAST else (
            (p.receiver,) if p.receiver in neighbours else ())
        if not receivers:
            self.counters.rejected += 1
        now = self.now_ns()
        for r in receivers:
            tau = self.links.draw(msg.step, p, r)
            if tau is None:
                self.counters.lost += 1
            else:
                heapq.heappush(self.queue, (now + round(tau * 1e9), next(self.order), r, msg))

    def forward(self) -> None:
        """Every packet whose delay has elapsed, in a Delivery to its receiver."""
        now, due = self.now_ns(), defaultdict(list)
        while self.queue and self.queue[0][0] <= now:
            _, _, r, msg = heapq.heappop(self.queue)
            due[r].append(msg)
        for r, messages in due.items():
            name = self.names[r]
            self.sequence[name] += 1
            self.counters.delivered += len(messages)
            self.inbox_pubs[name].publish(self.trust.seal(
                Delivery(vehicle=name, step=self.sequence[name], packets=messages),
                topics.inbox_topic(name)))

    def on_status(self, vehicle: str, data: bytes) -> None:
        if not self.trust.check(data, VehicleStatus, topics.status_topic(vehicle), vehicle):
            self.rejected["bad_mac"] += 1
            return
        try:
            head = status_head(data)
        except ValueError:
            self.rejected["malformed"] += 1
            return
        if head.vehicle != self.names.index(vehicle):
            self.rejected["unknown_sender"] += 1
        elif not self.last_status[vehicle] < head.step <= self.last_step:
            self.rejected["replay"] += 1
        else:
            self.last_status[vehicle], self.sent[vehicle] = head.step, head.tx
            self.heard[vehicle] = time.monotonic()
            self.started = self.started or time.monotonic()

    def publish_stats(self, force: bool = False) -> None:
        """RelayStats when a counter changed (`force`: now, the run's totals at its end)."""
        c, r = self.counters, self.rejected
        counters = (c.received, c.delivered, c.lost, c.rejected + sum(r.values()),
                    len(self.queue), *(r[reason] for reason in REASONS))
        if counters == self.last_stats and not force:
            return
        self.last_stats = counters
        step = min(self.last_status.values())
        stats = RelayStats(step=step, received=counters[0], delivered=counters[1],
                           lost=counters[2], rejected=counters[3], in_flight=counters[4],
                           **{f"rejected_{reason}": r[reason] for reason in REASONS})
        stats.header.stamp = time_msg(max(step, 0) * self.dt)
        self.stats_pub.publish(self.trust.seal(stats, topics.RELAY_STATS))


def steady_clock() -> Clock:
    """The monotonic clock, for the timers that must not run on ROS time (sim time)."""
    return Clock(clock_type=ClockType.STEADY_TIME)


def make_async_relay() -> tuple[AsyncRelayNode, Process]:
    node = AsyncRelayNode()
    ReadinessGate(node, topics.RELAY, node.needed(), trust=node.trust, sender=BASE,
                  ack_readers=node.readers, ack_pub=node.ack_pub,
                  started=lambda: node.started is not None)
    return node, Process([node], RunEnd(node, node.trust, node.last_step).exit_status)
