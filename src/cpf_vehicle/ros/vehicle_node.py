"""The vehicle node: one vehicle of a lockstep run. It only moves data; the vehicle's
mathematics is `VehicleRuntime.step`, the same call the in-process runner makes.

On Step k it waits until the relay's Delivery for step k holds the announced packets, runs the
step, publishes its packets (tagged k, only on trigger events and echoes), then its status k,
which acknowledges step k to the relay, and odometry. Data flow: docs/architecture.md.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
from cpf_msgs.msg import CoordinationPacket, Delivery, Step, VehicleStatus
from nav_msgs.msg import Odometry, Path
from rclpy.node import Node

from cpf_msgs_py import topics
from cpf_msgs_py.convert import (
    msg_to_packet,
    odometry_from_status,
    packet_to_msg,
    path_msg,
    status_to_msg,
)
from cpf_vehicle.runtime import VehicleRuntime

__all__ = ["VehicleSetup", "VehicleNode"]


@dataclass(frozen=True)
class VehicleSetup:
    """What the node needs of the run, from whoever loads the scenario."""

    runtime: VehicleRuntime
    dt: float
    desired_path: np.ndarray       # (N, 3) points of z_d(gamma) over the run, for viewers


# (scenario_file, base_dir, vehicle name) -> VehicleSetup
SetupLoader = Callable[[str, str, str], VehicleSetup]


class VehicleNode(Node):
    """One vehicle of a lockstep run, in the namespace of its name (`/<vehicle>/...`)."""

    def __init__(self, load_setup: SetupLoader, **node_kwargs):
        super().__init__("vehicle", start_parameter_services=False, **node_kwargs)
        file = self.declare_parameter("scenario_file", "").value
        base_dir = self.declare_parameter("base_dir", "").value
        self.vehicle = self.declare_parameter("vehicle", "").value
        recorder = self.declare_parameter("recorder", True).value   # is the run recorded?
        # the full-rate record is the status; viewers (RViz, `cpf topic echo`) need no more
        # than 10 Hz of sim time, and it halves the per-step traffic
        odom_period = self.declare_parameter("odom_period", 0.1).value
        setup = load_setup(file, base_dir, self.vehicle)
        self.runtime, self.dt = setup.runtime, setup.dt
        self.odom_every = max(1, round(odom_period / self.dt))
        self.pending: Step | None = None
        self.inbox: dict[int, list] = {}

        lockstep = topics.lockstep_qos()
        self.packets_pub = self.create_publisher(CoordinationPacket,
                                                 topics.packets_topic(self.vehicle), lockstep)
        self.status_pub = self.create_publisher(VehicleStatus, topics.status_topic(self.vehicle),
                                                lockstep)
        self.odom_pub = self.create_publisher(Odometry, topics.odom_topic(self.vehicle), lockstep)
        self.path_pub = self.create_publisher(Path, topics.path_topic(self.vehicle),
                                              topics.latched_qos())
        self.step_sub = self.create_subscription(Step, topics.STEP, self.on_step, lockstep)
        self.inbox_sub = self.create_subscription(Delivery, topics.inbox_topic(self.vehicle),
                                                  self.on_delivery, lockstep)
        self.path_pub.publish(path_msg(setup.desired_path, 0.0))
        # relay + recorder read packets and statuses; the clock and the recorder the ready Ack
        self.readers = 1 + int(recorder)
        self.needed = [("packet readers", self.packets_pub.get_subscription_count, self.readers),
                       ("status readers", self.status_pub.get_subscription_count, self.readers),
                       (f"a {topics.STEP} writer", self.step_sub.get_publisher_count, 1),
                       ("an inbox writer", self.inbox_sub.get_publisher_count, 1)]

    def on_step(self, msg: Step) -> None:
        self.pending = msg
        self.try_step()

    def on_delivery(self, msg: Delivery) -> None:
        if msg.step in self.inbox or (self.pending is not None and msg.step < self.pending.step):
            self.runtime.logic.reject("stale_delivery")
            return
        self.inbox[msg.step] = list(msg.packets)
        self.try_step()

    def try_step(self) -> None:
        """Run the pending step once its Delivery is complete (the Step says how many)."""
        step = self.pending
        if step is None:
            return
        expected = step.inbox_counts[step.vehicles.index(self.vehicle)]
        delivered = self.inbox.get(step.step, [])
        if len(delivered) < expected:
            return          # the relay's Delivery for this step is still on its way
        self.pending = None
        self.inbox.pop(step.step, None)
        sent, status = self.runtime.step(step.step, self.packets_of(delivered))
        for p in sent:
            self.packets_pub.publish(packet_to_msg(p, step.step))
        self.status_pub.publish(status_to_msg(status, self.vehicle))     # step k is done
        if step.step % self.odom_every == 0:
            self.odom_pub.publish(odometry_from_status(status, self.vehicle))

    def packets_of(self, messages: list) -> list:
        """The delivered messages as packets; a malformed one is rejected and counted."""
        packets = []
        for m in messages:
            try:
                packets.append(msg_to_packet(m, self.dt))
            except (ValueError, TypeError):
                self.runtime.logic.reject("malformed")
        return packets
