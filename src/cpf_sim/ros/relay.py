"""The relay node: the communication medium of a run (topology, delays, loss, all seeded).

It only moves data: scheduling is the scenario's medium (`cpf_coordination.links.Relay` or the
acoustic channel), the very object the in-process runner uses. A vehicle's status k
acknowledges step k, announces its packets and gives its position (each vehicle process
writes its vehicles' statuses of a step in one StatusBatch); with all of them in, the
relay publishes the Deliveries due at k+1 (the senders' messages, unchanged), the acoustic
frames decided, and Ack{k} (docs/architecture.md, "One step, through both runners").
It runs in the base process, beside the clock (`cpf_sim.ros.base`).
"""
from __future__ import annotations

import math
import time
from collections import Counter, defaultdict

import numpy as np
from cpf_msgs.msg import (
    Ack,
    CoordinationPacket,
    Delivery,
    FrameLog,
    RelayStats,
    StatusBatch,
    VehicleStatus,
)
from rclpy.node import Node

from cpf_coordination.links import kinematics
from cpf_coordination.packets import Kind, Packet
from cpf_msgs_py import topics
from cpf_msgs_py.acceptance import REASONS, PacketAcceptance
from cpf_msgs_py.convert import frame_log_msg, packet_to_msg, time_msg
from cpf_msgs_py.signing import BASE, Trust
from cpf_msgs_py.status_batch import batch_statuses
from cpf_msgs_py.status_cdr import StatusHead, status_head
from cpf_sim.keys.key_file import read_keys
from cpf_sim.scenario.definition import load_run_scenario
from cpf_sim.scenario.divergence import DivergenceMonitor

from .participant import ReadinessGate, Requirement, RunEnd
from .runtime import Process


class RelayNode(Node):
    """The medium between the vehicles, stepped by their statuses."""

    def __init__(self):
        super().__init__("relay", start_parameter_services=False)
        scenario = open_relay_node(self)
        self.relay = scenario.relay()
        self.step = 0                                   # next step to close
        self.acks: dict[int, dict[str, int]] = defaultdict(dict)   # step -> vehicle -> sent
        self.sent_so_far = dict.fromkeys(self.names, 0)   # cumulative tx + echoes per vehicle
        self.packets: dict[int, list[Packet]] = defaultdict(list)  # step -> packets sent
        self.counts: Counter[tuple[int, str]] = Counter()          # (step, vehicle) -> packets
        self.messages: dict[Packet, CoordinationPacket] = {}        # in flight: what was sent
        self.pending: Counter[Packet] = Counter()                    # deliveries still due
        # every vehicle's gamma and PF error of the step being closed, for the monitor
        self.monitor = DivergenceMonitor(scenario.divergence, scenario.graph.edges,
                                         scenario.offsets)
        self.errors: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        # the acoustic channel: every vehicle's (position, attitude, body velocity) per step
        self.poses: dict[int, list] = defaultdict(lambda: [None] * len(self.names))
        self.closed_at = None          # wall time the last step closed (None: not started)
        self.last_stats = None

        open_relay_endpoints(self)
        # one status writer per vehicle process (a remote vehicle is one; 0: one per vehicle)
        self.status_writers = (self.declare_parameter("vehicle_processes", 0).value
                               or len(self.names))
        self.batch_sub = self.create_subscription(StatusBatch, topics.STATUSES, self.on_batch,
                                                  topics.lockstep_qos(), raw=True)
        self.create_timer(0.25, self.report_waiting)

    def needed(self) -> list[Requirement]:
        """Every endpoint matched: inboxes and stats read by their vehicle or the clock (and the
        recorder), every vehicle's packets written, and the statuses by every vehicle process."""
        out = [Requirement(f"{topics.inbox_topic(n)} readers", p.get_subscription_count,
                           self.readers) for n, p in self.inbox_pubs.items()]
        out.append(Requirement(f"{topics.RELAY_STATS} readers",
                               self.stats_pub.get_subscription_count, self.readers))
        if self.readers > 1:          # the recorder reads the frame records
            out.append(Requirement(f"{topics.RELAY_FRAMES} readers",
                                   self.frames_pub.get_subscription_count, 1))
        out += [Requirement(f"{s.topic_name} writer", s.get_publisher_count, 1)
                for s in self.packet_subs]
        out.append(Requirement(f"{topics.STATUSES} writers", self.batch_sub.get_publisher_count,
                               self.status_writers))
        return out

    def on_packet(self, vehicle: str, msg: CoordinationPacket) -> None:
        reason, p = self.acceptance.refusal(vehicle, msg, step=self.step)
        if reason:
            self.rejected[reason] += 1
            return
        self.packets[msg.step].append(p)
        self.messages[p] = msg
        self.counts[(msg.step, vehicle)] += 1
        self.try_close()

    def on_batch(self, data: bytes) -> None:
        """A vehicle process's StatusBatch: each piece is taken as the status of the vehicle
        its head names, so its tag is checked with that vehicle's key (a piece forged for
        another vehicle fails there); a batch that is not one is refused whole."""
        try:
            statuses = batch_statuses(data, len(self.names))
        except ValueError:
            self.rejected["malformed"] += 1
            return
        for i, piece in statuses:
            if i >= 0:
                self.on_status(self.names[i], piece)
            else:
                self.rejected["malformed"] += 1

    def on_status(self, vehicle: str, data: bytes) -> None:
        # the head holds all the relay needs: decoding the whole status every step would cost
        # the lockstep run (the tag, over all of it, is checked first)
        reason, msg = "bad_mac", None
        if self.trust.check(data, VehicleStatus, topics.status_topic(vehicle), vehicle):
            try:
                msg = status_head(data)
            except ValueError:
                reason = "malformed"
        reason = self.status_refusal(vehicle, msg) if msg is not None else reason
        if reason:
            self.rejected[reason] += 1
            return
        if self.closed_at is None:
            self.closed_at = time.monotonic()        # the run has started
        total = msg.tx + msg.echoes
        self.acks[msg.step][vehicle] = total - self.sent_so_far[vehicle]
        self.sent_so_far[vehicle] = total
        n = len(self.names)
        gamma, pf = self.errors.setdefault(msg.step, (np.empty(n), np.empty(n)))
        i = self.names.index(vehicle)
        gamma[i], pf[i] = msg.gamma, msg.pf_error
        if self.relay.uses_positions:
            self.poses[msg.step][i] = (msg.position, msg.orientation, msg.linear_velocity)
        self.try_close()

    def status_refusal(self, vehicle: str, msg: StatusHead) -> str:
        if msg.vehicle != self.names.index(vehicle):
            return "unknown_sender"
        if vehicle in self.acks.get(msg.step, {}):
            return "replay"
        if msg.step != self.step:
            return "stale"
        if msg.tx + msg.echoes < self.sent_so_far[vehicle]:
            return "malformed"               # cumulative counters never decrease
        return ""

    def step_complete(self, k: int) -> bool:
        acks = self.acks.get(k, {})
        return len(acks) == len(self.names) and all(
            self.counts[(k, n)] >= acks[n] for n in self.names)

    def try_close(self) -> None:
        """Close every step whose acks and announced packets are all in."""
        while self.step_complete(k := self.step):
            sent = self.packets.pop(k, [])
            for p, _receiver, _due in self.relay.submit(k, sent, self.kinematics(k)):
                self.pending[p] += 1
            for p in list(self.messages):       # lost or refused on every link
                self.release(p)
            records = self.relay.pop_records()
            if records:
                self.frames_pub.publish(self.trust.seal(frame_log_msg(k, self.dt, records),
                                                        topics.RELAY_FRAMES))
            deliveries = [self.deliver(k + 1, name, packets) for name, packets in
                          zip(self.names, self.due_per_vehicle(k + 1), strict=True)]
            self.publish_stats(k)
            self.monitor.observe(k * self.dt, *self.errors.pop(k))
            at = self.monitor.diverged_at
            self.ack_pub.publish(self.trust.seal(Ack(
                step=k, participant=topics.RELAY,
                sent=sum(p.kind is Kind.DATA for p in sent), vehicles=self.names,
                deliveries=deliveries, diverged_at=math.nan if at is None else at,
                divergence_cause=self.monitor.cause), topics.ACK))
            self.closed_at = time.monotonic()
            del self.acks[k]
            for n in self.names:
                self.counts.pop((k, n), None)
            self.step = k + 1

    def kinematics(self, k: int):
        """Every vehicle's kinematics at t_k from its status k (acoustic channel only)."""
        if not self.relay.uses_positions:
            return None
        pos, att, vel = zip(*self.poses.pop(k), strict=True)
        return kinematics(pos, att, vel)

    def release(self, p: Packet) -> None:
        """Forget a packet's message once nothing of it is due or undecided in the medium."""
        if not self.pending[p] and not self.relay.holds(p):
            self.pending.pop(p, None)
            self.messages.pop(p, None)

    def due_per_vehicle(self, step: int) -> list[list[Packet]]:
        due = self.relay.due(step)
        return [due.get(i, []) for i in range(len(self.names))]

    def deliver(self, step: int, vehicle: str, packets: list[Packet]) -> int:
        """Publish the Delivery of `packets` (the senders' own messages, or as their modems
        stamped them) to one inbox."""
        if packets:
            self.inbox_pubs[vehicle].publish(self.trust.seal(
                Delivery(vehicle=vehicle, step=step,
                         packets=[self.delivered(p) for p in packets]),
                topics.inbox_topic(vehicle)))
        for p in packets:
            self.pending[p] -= 1
            self.release(p)
        return len(packets)

    def delivered(self, p: Packet) -> CoordinationPacket:
        """A packet's message as delivered: the sender's own, or, for a frame the modems
        stamped, with the sender modem's transmission stamp (and its tag, the modem holding
        the sender's key) and the receiver modem's reception stamp."""
        sent = self.messages[p]
        if not p.stamped:
            return sent
        m = packet_to_msg(p, sent.step)
        self.trust.sign_packet(m, p, self.names[p.sender])
        return m

    def publish_stats(self, k: int, waiting_for: list[str] | None = None) -> None:
        """RelayStats at step 0, whenever a counter changed, and while a step waits (the last
        one holds the run's totals; a quiet channel costs nothing per step)."""
        c, r = self.relay.counters, self.rejected
        counters = (c.received, c.delivered, c.lost, c.rejected + sum(r.values()),
                    self.relay.in_flight, *(r[reason] for reason in REASONS))
        if k > 0 and counters == self.last_stats and waiting_for is None:
            return
        self.last_stats = counters
        stats = RelayStats(step=k, received=counters[0], delivered=counters[1],
                           lost=counters[2], rejected=counters[3], in_flight=counters[4],
                           waiting_for=waiting_for or [],
                           **{f"rejected_{reason}": r[reason] for reason in REASONS})
        stats.header.stamp = time_msg(max(k, 0) * self.dt)
        self.stats_pub.publish(self.trust.seal(stats, topics.RELAY_STATS))

    def report_waiting(self) -> None:
        """Name the vehicles step `self.step` still waits for, once it has waited 1 s."""
        if self.closed_at is not None and time.monotonic() - self.closed_at > 1.0:
            k, acks = self.step, self.acks.get(self.step, {})
            missing = [n for n in self.names
                       if n not in acks or self.counts[(k, n)] < acks[n]]
            self.publish_stats(k - 1, missing)


def open_relay_node(relay: Node):
    """What a relay node, lockstep or async, reads first: its scenario (returned), keys,
    trust, vehicles, step, readers per vehicle, packet acceptance and refusal counts."""
    scenario = load_run_scenario(relay.declare_parameter("scenario_file", "").value,
                                 relay.declare_parameter("base_dir", "").value)
    relay.keys = read_keys(relay.declare_parameter("keys_file", "").value, scenario.names,
                           base=True)
    relay.trust, relay.last_step = Trust(relay.keys, scenario.names), scenario.n_steps - 1
    relay.readers = 1 + int(relay.declare_parameter("recorder", True).value)
    relay.names, relay.dt = scenario.names, scenario.dt
    relay.acceptance = PacketAcceptance(relay.names, relay.dt, relay.keys)
    relay.rejected = Counter()                           # by reason (RelayStats)
    return scenario


def open_relay_endpoints(relay: Node) -> None:
    """The endpoints of a relay node, lockstep or async (each vehicle's inbox writer and
    packets reader, the Ack, RelayStats and FrameLog writers), as its attributes; its
    callback is `relay.on_packet(vehicle, msg)`. (The statuses: a lockstep relay reads
    /cpf/statuses, an async one `open_status_readers`.)"""
    lockstep = topics.lockstep_qos()
    relay.inbox_pubs = {n: relay.create_publisher(Delivery, topics.inbox_topic(n), lockstep)
                        for n in relay.names}
    relay.ack_pub = relay.create_publisher(Ack, topics.ACK, lockstep)
    relay.stats_pub = relay.create_publisher(RelayStats, topics.RELAY_STATS, lockstep)
    # an async relay publishes no frame on it, but the recorder waits to match a writer
    relay.frames_pub = relay.create_publisher(FrameLog, topics.RELAY_FRAMES, lockstep)
    relay.packet_subs = [
        relay.create_subscription(CoordinationPacket, topics.packets_topic(n),
                                  lambda m, n=n: relay.on_packet(n, m), lockstep)
        for n in relay.names]


def open_status_readers(relay: Node) -> None:
    """An async relay's reader of each vehicle's /<v>/status (`relay.status_subs`), whose
    callback is `relay.on_status(vehicle, bytes)`."""
    relay.status_subs = [
        relay.create_subscription(VehicleStatus, topics.status_topic(n),
                                  lambda m, n=n: relay.on_status(n, m), topics.lockstep_qos(),
                                  raw=True)
        for n in relay.names]


def make_relay() -> Process:
    node = RelayNode()
    ReadinessGate(node, topics.RELAY, node.needed(), trust=node.trust, sender=BASE,
                  ack_readers=node.readers, ack_pub=node.ack_pub,
                  started=lambda: node.closed_at is not None)
    return Process([node], RunEnd(node, node.trust, node.last_step).exit_status)
