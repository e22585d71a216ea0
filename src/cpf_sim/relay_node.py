"""The relay node: the communication medium of a run (topology, delays, loss, all seeded).

It only moves data: scheduling is `cpf_coordination.links.Relay`, the very object the
in-process runner uses. A vehicle's VehicleStatus k is its acknowledgement of step k: it comes
after the vehicle's packets of step k, and its cumulative tx + echoes say how many there are.
Once the relay holds every vehicle's status k and all the packets they announce, it schedules
them, publishes the Delivery due at step k+1 to each vehicle's inbox, then Ack{k, packets
sent, deliveries for k+1 per vehicle} to the clock. While it waits over a second for a step,
it says for which vehicles in RelayStats.waiting_for (so the clock can name a dead one).

    python -m cpf_sim.relay_node --ros-args -p scenario_file:=run/scenario.yaml
"""
from __future__ import annotations

import sys
import time
from collections import defaultdict

from cpf_coordination.config import ConfigError
from cpf_msgs.msg import Ack, CoordinationPacket, Delivery, RelayStats, VehicleStatus
from cpf_msgs_py import topics
from cpf_msgs_py.convert import packet_from, packet_to_msg, time_msg
from cpf_msgs_py.lean_node import LeanNode, run_node
from cpf_vehicle.node import load_run_scenario


class RelayNode(LeanNode):
    def __init__(self):
        super().__init__("relay")
        self.declare_parameter("scenario_file", "")
        self.declare_parameter("base_dir", "")
        self.declare_parameter("recorder", True)
        scenario = load_run_scenario(self)
        self.names, self.dt = scenario.names, scenario.dt
        self.relay = scenario.relay()
        self.step = 0                                   # next step to close
        self.acks: dict[int, dict[str, int]] = defaultdict(dict)   # step -> vehicle -> sent
        self.sent_so_far = dict.fromkeys(self.names, 0)   # cumulative tx + echoes per vehicle
        self.closed_at = None          # wall time the last step closed (None: not started)
        self.packets: dict[int, list] = defaultdict(list)
        self.counts: dict[tuple[int, str], int] = defaultdict(int)
        self.malformed = 0
        self.last_stats = None

        lockstep = topics.lockstep_qos()
        self.inbox_pubs = {n: self.create_publisher(Delivery, topics.inbox_topic(n), lockstep)
                           for n in self.names}
        self.ack_pub = self.create_publisher(Ack, topics.ACK, lockstep)
        self.stats_pub = self.create_publisher(RelayStats, topics.RELAY_STATS, lockstep)
        self.packet_subs = [
            self.create_subscription(CoordinationPacket, topics.packets_topic(n),
                                     lambda m, n=n: self.on_packet(n, m), lockstep)
            for n in self.names]
        self.status_subs = [
            self.create_subscription(VehicleStatus, topics.status_topic(n),
                                     lambda m, n=n: self.on_status(n, m), lockstep)
            for n in self.names]
        self.stop_at_run_end()
        recorder = 1 if self.get_parameter("recorder").value else 0
        self.needed = [(p.get_subscription_count, 1 + recorder) for p in self.inbox_pubs.values()]
        # Ack readers: clock, recorder; RelayStats readers: clock, recorder
        self.needed += [(self.ack_pub.get_subscription_count, 1 + recorder),
                        (self.stats_pub.get_subscription_count, 1 + recorder)]
        self.needed += [(s.get_publisher_count, 1) for s in self.packet_subs + self.status_subs]
        self.ready_timer = self.create_timer(0.05, self.announce_ready)
        self.create_timer(0.25, self.report_waiting)

    def announce_ready(self):
        if all(count() >= n for count, n in self.needed):
            self.ready_timer.cancel()
            self.ack_pub.publish(Ack(step=topics.READY_STEP, participant=topics.RELAY))

    def on_packet(self, vehicle: str, msg: CoordinationPacket):
        p = packet_from(msg, self.names.index(vehicle), self.dt)
        if p is None or msg.step < self.step:
            self.malformed += 1      # malformed, not this topic's vehicle, or for a closed step
            return
        self.packets[msg.step].append(p)
        self.counts[(msg.step, vehicle)] += 1
        self.try_close()

    def on_status(self, vehicle: str, msg: VehicleStatus):
        if msg.step < self.step or vehicle in self.acks[msg.step]:
            self.malformed += 1      # a status for a step already closed, or a duplicate
            return
        if self.closed_at is None:
            self.closed_at = time.monotonic()        # the run has started
        total = msg.tx + msg.echoes
        self.acks[msg.step][vehicle] = total - self.sent_so_far[vehicle]
        self.sent_so_far[vehicle] = total
        self.try_close()

    def try_close(self):
        """Close every step whose acks and announced packets are all in."""
        while True:
            k, acks = self.step, self.acks.get(self.step, {})
            if len(acks) < len(self.names) or any(
                    self.counts[(k, n)] < acks[n] for n in self.names):
                return
            self.relay.submit(k, self.packets.pop(k, []))
            due = self.relay.due(k + 1)
            deliveries = []
            for i, name in enumerate(self.names):
                packets = due.get(i, [])
                deliveries.append(len(packets))
                if packets:
                    self.inbox_pubs[name].publish(Delivery(
                        step=k + 1, packets=[packet_to_msg(p, round(p.stamp / self.dt))
                                             for p in packets]))
            self.publish_stats(k)
            self.ack_pub.publish(Ack(step=k, participant=topics.RELAY, sent=sum(acks.values()),
                                     vehicles=self.names, deliveries=deliveries))
            self.closed_at = time.monotonic()
            del self.acks[k]
            for n in self.names:
                self.counts.pop((k, n), None)
            self.step = k + 1

    def publish_stats(self, k: int, waiting_for: list[str] | None = None):
        """RelayStats at step 0, whenever a counter changed, and while a step waits (the last
        one holds the run's totals; a quiet channel costs nothing per step)."""
        c = self.relay.counters
        counters = (c.received, c.delivered, c.lost, c.rejected + self.malformed,
                    self.relay.in_flight)
        if k > 0 and counters == self.last_stats and waiting_for is None:
            return
        self.last_stats = counters
        stats = RelayStats(step=k, received=counters[0], delivered=counters[1],
                           lost=counters[2], rejected=counters[3], in_flight=counters[4],
                           waiting_for=waiting_for or [])
        stats.header.stamp = time_msg(max(k, 0) * self.dt)
        self.stats_pub.publish(stats)

    def report_waiting(self):
        """Name the vehicles step `self.step` still waits for, once it has waited 1 s."""
        if self.closed_at is not None and time.monotonic() - self.closed_at > 1.0:
            k, acks = self.step, self.acks.get(self.step, {})
            missing = [n for n in self.names
                       if n not in acks or self.counts[(k, n)] < acks[n]]
            self.publish_stats(k - 1, missing)



def main(argv=None) -> int:
    return run_node(RelayNode, label="relay", argv=argv, refused=(ConfigError,))


if __name__ == "__main__":
    sys.exit(main())
