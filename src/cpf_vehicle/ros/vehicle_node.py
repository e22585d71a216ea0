"""The vehicle node: one vehicle of a lockstep run. It only moves data; the vehicle's mathematics
is `VehicleRuntime.step`, the same call the in-process runner makes.

On Step k it waits until the relay's Delivery for step k holds the announced packets, runs the
step, publishes its packets (tagged k and signed with its key), then its status k, which
acknowledges step k to the relay. The status, signed with its key, goes out in its process's
StatusBatch of step k (`ProcessLink`), once every vehicle of the process ran k. Its
`/<v>/status` and `/<v>/odom` are for tools and viewers, written while one reads them; the
recorder writes the odometry of the recording from the status (D39, D40).
Every message it reads must carry the base's tag for this vehicle, topic and run (its link key:
`cpf_msgs_py.signing`), and a Delivery must name it; the packets in a Delivery are those the
relay found to carry their sender's tag. The rest is refused and counted (docs/interfaces.md,
"Authentication").
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
from cpf_msgs.msg import CoordinationPacket, Delivery, StatusBatch, Step, VehicleStatus
from nav_msgs.msg import Odometry, Path
from rclpy.node import Node

from cpf_coordination.auth import KeySet
from cpf_msgs_py import topics
from cpf_msgs_py.convert import packet_to_msg
from cpf_msgs_py.signing import BASE, Trust
from cpf_msgs_py.status_batch import batch_to_cdr
from cpf_msgs_py.status_cdr import odometry_to_cdr, path_to_cdr, status_to_cdr
from cpf_msgs_py.step_cdr import StepHead, StepReader
from cpf_vehicle.runtime import VehicleRuntime

from .inbox import lockstep_step
from .plant_link import PlantLink

__all__ = ["VehicleSetup", "VehicleNodeBase", "ProcessLink", "VehicleNode"]


@dataclass(frozen=True)
class VehicleSetup:
    """What the node needs of the run, from whoever loads the scenario."""

    runtime: VehicleRuntime
    dt: float
    names: tuple[str, ...]         # the run's vehicles, by index
    last_step: int
    keys: KeySet                   # this host's: its vehicles' link keys (and the nonce)
    desired_path: np.ndarray       # (N, 3) points of z_d(gamma) over the run, for viewers


# (scenario_file, base_dir, vehicle name, keys_file) -> VehicleSetup
SetupLoader = Callable[[str, str, str, str], VehicleSetup]


class VehicleNodeBase(Node):
    """What the vehicle nodes of both clocks share (this one and the async run's
    `AsyncVehicleNode`): the run's parameters and setup, the keys, the packets, odometry and
    path writers, the status writer of `/<v>/status` (the run's in an async run; in lockstep
    the statuses go in the process's StatusBatch, and this topic is for tools and viewers),
    the inbox reader, the external plant's link, and the endpoints the readiness gate waits
    for (`endpoints`)."""

    def __init__(self, load_setup: SetupLoader, *, asynchronous: bool, **node_kwargs):
        super().__init__("vehicle", start_parameter_services=False, **node_kwargs)
        file = self.declare_parameter("scenario_file", "").value
        base_dir = self.declare_parameter("base_dir", "").value
        self.vehicle = self.declare_parameter("vehicle", "").value
        keys_file = self.declare_parameter("keys_file", "").value
        recorder = self.declare_parameter("recorder", True).value   # is the run recorded?
        setup = self.setup = load_setup(file, base_dir, self.vehicle, keys_file)
        self.runtime, self.dt = setup.runtime, setup.dt
        self.trust = Trust(setup.keys, setup.names)     # nonce None: a remote vehicle's, until
        self.inbox_topic = topics.inbox_topic(self.vehicle)     # it reads the run's scenario
        self.status_topic = topics.status_topic(self.vehicle)
        self.odom_every = topics.odom_every(self.dt)
        self.step_bytes = topics.step_bytes_max(setup.names)    # a longer Step is junk
        self.done = -1                         # the last step run

        lockstep = topics.lockstep_qos()
        self.packets_pub = self.create_publisher(CoordinationPacket,
                                                 topics.packets_topic(self.vehicle), lockstep)
        # the run's in an async run; in lockstep a viewer's (D39), which must never hold the
        # run back, as the odometry's
        self.status_pub = self.create_publisher(
            VehicleStatus, self.status_topic, lockstep if asynchronous else topics.viewer_qos())
        # an external plant publishes the odometry (the vehicle reads it); else the vehicle
        self.plant = (PlantLink(self, self.runtime, self.vehicle, self.on_odometry,
                                asynchronous=asynchronous)
                      if self.runtime.external is not None else None)
        self.odom_pub = (self.create_publisher(Odometry, topics.odom_topic(self.vehicle),
                                               topics.viewer_qos()) if self.plant is None else None)
        self.path_pub = self.create_publisher(Path, topics.path_topic(self.vehicle),
                                              topics.latched_qos())
        self.inbox_sub = self.create_subscription(Delivery, self.inbox_topic,
                                                  self.on_delivery, lockstep, raw=True)
        self.path_pub.publish(path_to_cdr(setup.desired_path, 0.0))
        # relay + recorder read packets and statuses; the clock and the recorder the ready Ack
        self.readers = 1 + int(recorder)

    def endpoints(self, step_sub, status_pub) -> list[tuple]:
        """What must be matched before the vehicle is ready, `step_sub` reading the Steps and
        `status_pub` writing the statuses."""
        return [("packet readers", self.packets_pub.get_subscription_count, self.readers),
                ("status readers", status_pub.get_subscription_count, self.readers),
                (f"a {topics.STEP} writer", step_sub.get_publisher_count, 1),
                ("an inbox writer", self.inbox_sub.get_publisher_count, 1),
                *(self.plant.needed if self.plant is not None else ())]

    def reject(self, reason: str) -> None:
        self.runtime.logic.reject(reason)

    def open_delivery(self, data: bytes):
        """The Delivery of `data` if it is the base's, for this vehicle; else None, refused
        and counted."""
        msg, reason = self.trust.open(data, Delivery, self.inbox_topic, BASE, self.vehicle)
        if reason:
            return self.reject(reason)
        if msg.vehicle != self.vehicle:
            return self.reject("misaddressed_delivery")
        return msg

    def publish_packets(self, sent: list, step: int) -> None:
        """The step's packets, each tagged with the step and signed with the vehicle's key."""
        for p in sent:
            m = packet_to_msg(p, step)
            self.trust.sign_packet(m, p, self.vehicle)
            self.packets_pub.publish(m)


class ProcessLink:
    """A lockstep vehicle process's one reader of /cpf/step and one writer of /cpf/statuses.
    It hands each Step's bytes to every vehicle node of the process in turn (`receivers`,
    their `on_step`): each still checks its own link tag and reads its own inbox count. And it
    writes the statuses of step k, each sealed by its own vehicle, in one StatusBatch once
    every vehicle of the process gave its own (`add_status`). So the middleware carries one
    Step sample and one status sample a step per process, not one per vehicle (D37, D39)."""

    def __init__(self, node: Node):
        self.receivers: list[Callable[[bytes], None]] = []
        qos = topics.lockstep_qos()
        self.sub = node.create_subscription(Step, topics.STEP, self.on_step, qos, raw=True)
        self.status_pub = node.create_publisher(StatusBatch, topics.STATUSES, qos)
        self.statuses: list[bytes] = []        # of the step being run: one step at a time

    def on_step(self, data: bytes) -> None:
        for receive in self.receivers:
            receive(data)

    def add_status(self, sealed: bytes) -> None:
        """A vehicle's sealed status of the step; the batch goes out with the last one (Step
        k+1 comes only after every status of k is in, so one step is in flight). Padded with
        zeros to 4 bytes, as the middleware delivers a message of its own (the tag leaves
        trailing zeros out), so a piece is byte for byte what `/<v>/status` would carry."""
        self.statuses.append(sealed + bytes(-len(sealed) % 4))
        if len(self.statuses) == len(self.receivers):
            self.status_pub.publish(batch_to_cdr(self.statuses))
            self.statuses = []


class VehicleNode(VehicleNodeBase):
    """One vehicle of a lockstep run, in the namespace of its name (`/<vehicle>/...`).
    `link`: the process's Step reader and status writer, made by its first vehicle (None: this
    one makes it)."""

    def __init__(self, load_setup: SetupLoader, link: ProcessLink | None = None,
                 **node_kwargs):
        super().__init__(load_setup, asynchronous=False, **node_kwargs)
        self.step_reader = StepReader(self.setup.names, self.vehicle)  # a Step read in place
        self.pending: StepHead | None = None
        self.inbox: dict[int, list] = {}
        self.link = link if link is not None else ProcessLink(self)
        self.link.receivers.append(self.on_step)
        self.needed = self.endpoints(self.link.sub, self.link.status_pub)

    def on_step(self, data: bytes) -> None:
        if len(data) > self.step_bytes:
            return self.reject("malformed")
        if not self.trust.check(data, Step, topics.STEP, BASE, self.vehicle):
            return self.reject("bad_mac")
        head = self.step_reader.read(data)        # None: not of this run's vehicles
        if head is None or not self.done + 1 == head.step <= self.setup.last_step:
            return self.reject("invalid_step")
        self.pending = head
        self.try_step()

    def on_odometry(self, msg: Odometry) -> None:
        self.plant.receive(msg)
        self.try_step()

    def on_delivery(self, data: bytes) -> None:
        msg = self.open_delivery(data)
        if msg is None:
            return None
        if msg.step in self.inbox or msg.step <= self.done \
                or msg.step > min(self.done + 1, self.setup.last_step):
            return self.reject("stale_delivery")
        self.inbox[msg.step] = list(msg.packets)
        self.try_step()

    def try_step(self) -> None:
        """Run the pending step once its Delivery is complete (the Step says how many)."""
        step = self.pending
        if step is None:
            return
        delivered = self.inbox.get(step.step, [])
        if len(delivered) < step.inbox_count:
            return          # the relay's Delivery for this step is still on its way
        if self.plant is not None and not self.plant.holds(step.step):
            return          # the plant's odometry of t_k is still on its way
        self.pending, self.done = None, step.step
        self.inbox.pop(step.step, None)
        sent, status = lockstep_step(self.runtime, step.step, delivered, len(self.setup.names))
        if self.plant is not None:
            self.plant.publish(step.step * self.dt)
        self.publish_packets(sent, step.step)
        # step k is done
        sealed = bytes(self.trust.seal_cdr(status_to_cdr(status, self.vehicle), VehicleStatus,
                                           self.status_topic, self.vehicle))
        self.link.add_status(sealed)
        if self.status_pub.get_subscription_count():    # a tool or viewer reads it (D39)
            self.status_pub.publish(sealed)
        # a viewer's odometry, while one reads it: the recorder writes its own from the
        # status (D40)
        if self.odom_pub is not None and step.step % self.odom_every == 0 \
                and self.odom_pub.get_subscription_count():
            self.odom_pub.publish(odometry_to_cdr(status, self.vehicle))
