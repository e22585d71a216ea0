"""The vehicle node: one vehicle of a lockstep run, in its own process.

It only moves data: the vehicle's mathematics is `VehicleRuntime.step` (the same call the
in-process runner makes). Lockstep: on Step k it waits until the relay's Delivery for step k
holds the announced number of packets, runs the step, publishes its packets (tagged k), then
its status k, which is its acknowledgement of step k to the relay (its cumulative tx + echoes
announce the packets), and odometry. Packets are published only on trigger events (DATA) and
as echoes (ECHO).

    python -m cpf_vehicle.node --ros-args -r __ns:=/auv1 -p vehicle:=auv1 \
        -p scenario_file:=run/scenario.yaml [-p base_dir:=scenarios] [-p recorder:=true]
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from rclpy.node import Node

from cpf_coordination.config import ConfigError
from cpf_msgs.msg import Ack, CoordinationPacket, Delivery, Step, VehicleStatus
from cpf_msgs_py import topics
from cpf_msgs_py.convert import (msg_to_packet, odometry_from_status, packet_to_msg, path_msg,
                                 status_to_msg)
from cpf_msgs_py.lean_node import LeanNode, run_node
from nav_msgs.msg import Odometry, Path as PathMsg


def load_run_scenario(node: Node):
    """The scenario named by the node's `scenario_file` / `base_dir` parameters."""
    from cpf_sim.scenario import load_yaml, scenario_from_dict
    file = node.get_parameter("scenario_file").value
    base = node.get_parameter("base_dir").value or str(Path(file).resolve().parent)
    return scenario_from_dict(load_yaml(Path(file)), file, Path(base))


class VehicleNode(LeanNode):
    def __init__(self):
        super().__init__("vehicle")
        self.declare_parameter("scenario_file", "")
        self.declare_parameter("base_dir", "")
        self.declare_parameter("vehicle", "")
        self.declare_parameter("recorder", True)     # wait for the recorder before "ready"
        # Odometry is for viewers (RViz, `cpf topic echo`); the full-rate record is the
        # status. 10 Hz of sim time is what a viewer needs and halves the per-step traffic.
        self.declare_parameter("odom_period", 0.1)
        scenario = load_run_scenario(self)
        self.name = self.get_parameter("vehicle").value
        if self.name not in scenario.names:
            raise ConfigError(scenario.file, "vehicle", self.name,
                              f"one of the scenario's agents {scenario.names}")
        self.index = scenario.names.index(self.name)
        self.runtime = scenario.runtime(self.index)
        self.dt = scenario.dt
        self.odom_every = max(1, round(self.get_parameter("odom_period").value / self.dt))
        self.pending: Step | None = None
        self.inbox: dict[int, list] = {}

        lockstep, latched = topics.lockstep_qos(), topics.latched_qos()
        self.packets_pub = self.create_publisher(CoordinationPacket,
                                                 topics.packets_topic(self.name), lockstep)
        self.status_pub = self.create_publisher(VehicleStatus, topics.status_topic(self.name),
                                                lockstep)
        self.odom_pub = self.create_publisher(Odometry, topics.odom_topic(self.name), lockstep)
        self.path_pub = self.create_publisher(PathMsg, topics.path_topic(self.name), latched)
        self.ack_pub = self.create_publisher(Ack, topics.ACK, lockstep)
        self.step_sub = self.create_subscription(Step, topics.STEP, self.on_step, lockstep)
        self.inbox_sub = self.create_subscription(Delivery, topics.inbox_topic(self.name),
                                                  self.on_delivery, lockstep)
        self.stop_at_run_end()
        self.path_pub.publish(self.desired_path(scenario))
        recorder = 1 if self.get_parameter("recorder").value else 0
        # writers must know their readers before the first step, or reliable delivery of the
        # first messages is not guaranteed: relay + recorder read packets and statuses; clock
        # and recorder read the ready Ack
        self.needed = [(self.packets_pub.get_subscription_count, 1 + recorder),
                       (self.status_pub.get_subscription_count, 1 + recorder),
                       (self.ack_pub.get_subscription_count, 1 + recorder),
                       (self.step_sub.get_publisher_count, 1),
                       (self.inbox_sub.get_publisher_count, 1)]
        self.ready_timer = self.create_timer(0.05, self.announce_ready)

    def desired_path(self, scenario) -> PathMsg:
        """The desired path z_d(gamma) over the run's nominal progress, for viewers."""
        agent = self.runtime.agent
        gammas = np.linspace(0.0, scenario.v_r * scenario.t_final, 400)
        return path_msg(np.array([agent.path.derivatives(g, 0)[0] for g in gammas]), 0.0)

    def announce_ready(self):
        if all(count() >= n for count, n in self.needed):
            self.ready_timer.cancel()
            self.ack_pub.publish(Ack(step=topics.READY_STEP, participant=self.name))

    # -- lockstep ----------------------------------------------------------------------------
    def on_step(self, msg: Step):
        self.pending = msg
        self.try_step()

    def on_delivery(self, msg: Delivery):
        if msg.step in self.inbox or (self.pending is not None and msg.step < self.pending.step):
            self.runtime.logic.reject("stale_delivery")
            return
        self.inbox[msg.step] = list(msg.packets)
        self.try_step()

    def try_step(self):
        step = self.pending
        if step is None:
            return
        expected = step.inbox_counts[step.vehicles.index(self.name)]
        delivered = self.inbox.get(step.step, [])
        if len(delivered) < expected:
            return          # the relay's Delivery for this step is still on its way
        self.pending = None
        self.inbox.pop(step.step, None)
        packets = []
        for m in delivered:
            try:
                packets.append(msg_to_packet(m, self.dt))
            except (ValueError, TypeError):
                self.runtime.logic.reject("malformed")
        sent, status = self.runtime.step(step.step, packets)
        for p in sent:
            self.packets_pub.publish(packet_to_msg(p, step.step))
        self.status_pub.publish(status_to_msg(status, self.name))     # step k is done
        if step.step % self.odom_every == 0:
            self.odom_pub.publish(odometry_from_status(status, self.name))



def main(argv=None) -> int:
    return run_node(VehicleNode, label="vehicle", argv=argv, refused=(ConfigError,))


if __name__ == "__main__":
    sys.exit(main())
