"""The vehicle node of an async run (`--clock async`): no barrier, its own timer.

On the clock's start (Step 0, whose `t` is the ROS time step 0 is due) it steps on its own
ROS timer at 1/dt of its own clock (`OwnTimer`). Deliveries from the relay are held as they
come; each step applies those sent at an earlier step (`lockstep_step`, the lockstep node's
call, then `VehicleRuntime.step`, the in-process runner's) and publishes
its packets and its status, whose header stamp is the ROS time the step started (the analysis
reads deadline misses and jitter from it). The tags and refusals are the lockstep node's
(`cpf_msgs_py.signing`); a Delivery carries the relay's sequence number in `step`, and one
that does not advance it is refused as a replay.

With `plant: external` (`PlantLink`, asynchronously) each step publishes its command on
`/<v>/cmd_vel` or `cmd_wrench` and uses the latest odometry held, whatever its stamp; older
than `max_age` in ROS time at the step, it gives the safe command, counted (D33, D30).
"""
from __future__ import annotations

import copy

from cpf_msgs.msg import Step
from nav_msgs.msg import Odometry
from rclpy.serialization import serialize_message

from cpf_msgs_py import topics
from cpf_msgs_py.convert import odometry_from_status, packet_to_msg, status_to_msg, time_msg
from cpf_msgs_py.signing import BASE
from cpf_vehicle.schedule import StepSchedule

from .inbox import lockstep_step
from .own_timer import OwnTimer
from .vehicle_node import SetupLoader, VehicleNodeBase

__all__ = ["AsyncVehicleNode"]


class AsyncVehicleNode(VehicleNodeBase):
    """One vehicle of an async run, in the namespace of its name (`/<vehicle>/...`)."""

    def __init__(self, load_setup: SetupLoader, **node_kwargs):
        super().__init__(load_setup, asynchronous=True, **node_kwargs)
        self.pending: Step | None = None    # the start, once received
        self.timer: OwnTimer | None = None
        self.held: list = []            # delivered messages not yet applied
        self.delivered = -1             # the relay's last Delivery sequence number
        self.step_sub = self.create_subscription(Step, topics.STEP, self.on_start,
                                                 topics.lockstep_qos(), raw=True)
        self.warm_up()
        self.needed = self.endpoints(self.step_sub, self.status_pub)

    def warm_up(self) -> None:
        """A throwaway copy steps once and its messages are built, tagged and serialized, so
        that the compiled kernels and the message code are loaded now, not in step 0 (half a
        second of CPU, then ~0.1 s: the first steps of a run would start late)."""
        sent, status = copy.deepcopy(self.runtime).step(0, [])
        msg = status_to_msg(status, self.vehicle)
        self.trust.seal(msg, self.status_topic, self.vehicle)   # serializes
        serialize_message(odometry_from_status(status, self.vehicle))
        for p in sent:
            serialize_message(packet_to_msg(p, 0))

    def on_start(self, data: bytes) -> None:
        if len(data) > self.step_bytes:
            return self.reject("malformed")
        msg, reason = self.trust.open(data, Step, topics.STEP, BASE, self.vehicle)
        if reason:
            return self.reject(reason)
        if self.pending is not None or msg.step != 0 or tuple(msg.vehicles) != self.setup.names:
            return self.reject("invalid_step")
        self.pending = msg
        clock = self.runtime.clock
        self.timer = OwnTimer(self, StepSchedule(msg.t, self.dt, clock.drift_ppm,
                                                 self.setup.last_step), self.step)

    def on_odometry(self, msg: Odometry) -> None:
        self.plant.receive(msg)

    def on_delivery(self, data: bytes) -> None:
        msg = self.open_delivery(data)
        if msg is None:
            return None
        if msg.step <= self.delivered:
            return self.reject("stale_delivery")
        self.delivered = msg.step
        self.held.extend(msg.packets)

    def step(self, k: int, started: float) -> None:
        """Step k, started at ROS time `started`: what is held and was sent before step k (a
        neighbour's step k may have run first: there is no barrier, but a packet is applied
        at the next step at the earliest, as in lockstep, D10)."""
        self.held, due = [m for m in self.held if m.step >= k], \
            [m for m in self.held if m.step < k]
        self.done = k
        if self.plant is not None:
            self.runtime.external.now = started       # the odometry's age is ROS time's
        sent, status = lockstep_step(self.runtime, k, due, len(self.setup.names))
        if self.plant is not None:
            self.plant.publish(started)
        self.publish_packets(sent, k)
        msg = status_to_msg(status, self.vehicle)
        msg.header.stamp = time_msg(started)          # when it ran, in ROS time
        self.status_pub.publish(self.trust.seal(msg, self.status_topic, self.vehicle))
        if self.odom_pub is not None and k % self.odom_every == 0:
            self.odom_pub.publish(odometry_from_status(status, self.vehicle))
