"""A forger on a run's ROS domain, holding no key (spawned by tests/test_faults.py):

    python tests/rogue.py --vehicles auv1 auv2 auv3 --from-step K --seconds S [--replays N]

It reads the run (nothing on the wire is secret), and from step K on it plays every attack of
the authentication issue, each a few times, against the live run:

- spoof: a packet on /auv1/packets from auv1, step now + 20, sequence 1e9, γ = 1e6;
- next_sequence: the last genuine auv1 packet with the next sequence and γ changed (old tag);
- replay: genuine auv1 packets published again, byte for byte (N of them in all);
- delivery: a forged Delivery for the next step on /auv2/inbox, holding the spoofed packet;
- step: forged Steps for the next step, one with vehicles = ["evil"];
- ack: an Ack spray naming the relay and every vehicle for the current and next steps;
- status: a forged VehicleStatus on /auv3/status for step now + 30 with tx = 0;
- control: a forged RunControl DONE, and a forged scenario (latched topics);
- control_replay: genuine Step, Delivery and Ack messages published again, byte for byte;
- malformed: packets with no wire form (sequence 2^40, step -5, receiver 300, kind 7), and
  bytes that are no message at all on the packets, status, step and ack topics.

Prints "ATTACKS <json of how many of each it sent>" on stdout when it is done.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections import Counter

import rclpy
from cpf_msgs.msg import (
    Ack,
    CoordinationPacket,
    Delivery,
    RunControl,
    Scenario,
    Step,
    VehicleStatus,
)
from rclpy.node import Node
from rclpy.serialization import deserialize_message

from cpf_msgs_py import topics
from cpf_sim.ros.runtime import LeanLoop

FAKE_TAG = [0xDE, 0xAD, 0xBE, 0xEF, 0, 1, 2, 3]


class Rogue(Node):
    """Listens to the run like any participant, and publishes what it must not."""

    def __init__(self, vehicles: list[str]):
        super().__init__("rogue", start_parameter_services=False)
        self.vehicles, self.step, self.sent = vehicles, -1, Counter()
        self.genuine: dict[str, list[bytes]] = {"packet": [], "step": [], "delivery": [],
                                                "ack": []}
        lockstep, latched = topics.lockstep_qos(), topics.latched_qos()
        first, second, third = vehicles[0], vehicles[1], vehicles[-1]
        self.packet_pub = self.create_publisher(CoordinationPacket, topics.packets_topic(first),
                                                lockstep)
        self.inbox_pub = self.create_publisher(Delivery, topics.inbox_topic(second), lockstep)
        self.status_pub = self.create_publisher(VehicleStatus, topics.status_topic(third),
                                                lockstep)
        self.step_pub = self.create_publisher(Step, topics.STEP, lockstep)
        self.ack_pub = self.create_publisher(Ack, topics.ACK, lockstep)
        self.control_pub = self.create_publisher(RunControl, topics.CONTROL, latched)
        self.scenario_pub = self.create_publisher(Scenario, topics.SCENARIO, latched)
        self.create_subscription(Step, topics.STEP, self.on_step, lockstep, raw=True)
        self.create_subscription(CoordinationPacket, topics.packets_topic(first),
                                 lambda b: self.keep("packet", b), lockstep, raw=True)
        self.create_subscription(Delivery, topics.inbox_topic(second),
                                 lambda b: self.keep("delivery", b), lockstep, raw=True)
        self.create_subscription(Ack, topics.ACK, lambda b: self.keep("ack", b), lockstep,
                                 raw=True)

    def on_step(self, data: bytes) -> None:
        if self.keep("step", data):
            self.step = max(self.step, deserialize_message(data, Step).step)

    def keep(self, kind: str, data: bytes) -> bool:
        """Keep a genuine message (not one of its own, heard back) to replay it later."""
        own = len(data) < 12 or list(data[4:12]) == FAKE_TAG or data[4:12] == b"\x00" * 8
        if not own and len(self.genuine[kind]) < 2000:
            self.genuine[kind].append(data)
        return not own

    def attack(self, round_: int, replays: int) -> None:
        """One round of every attack, at the step the run is at now."""
        k, names = self.step, self.vehicles
        spoof = CoordinationPacket(mac=FAKE_TAG, step=k + 20, sender=0, receiver=-1,
                                   sequence=10**9, kind=CoordinationPacket.DATA, gamma=1e6)
        self.publish("spoof", self.packet_pub, spoof)
        if self.genuine["packet"]:
            last = deserialize_message(self.genuine["packet"][-1], CoordinationPacket)
            last.sequence, last.gamma, last.step = last.sequence + 1, last.gamma + 5.0, k
            self.publish("next_sequence", self.packet_pub, last)
            for data in self.genuine["packet"][-replays:]:
                self.publish("replay", self.packet_pub, data)
        self.publish("delivery", self.inbox_pub, Delivery(mac=FAKE_TAG, step=k + 1,
                                                          packets=[spoof]))
        counts = [0] * len(names)
        self.publish("step", self.step_pub, Step(mac=FAKE_TAG, step=k + 1, t=0.0,
                                                 vehicles=names, inbox_counts=counts))
        self.publish("step", self.step_pub, Step(mac=FAKE_TAG, step=k + 1, vehicles=["evil"],
                                                 inbox_counts=[0]))
        for step in (k, k + 1):
            for who in [topics.RELAY, topics.RECORDER, *names]:
                self.publish("ack", self.ack_pub, Ack(mac=FAKE_TAG, step=step, participant=who,
                                                      vehicles=names, deliveries=counts))
        self.publish("status", self.status_pub, VehicleStatus(mac=FAKE_TAG, step=k + 30,
                                                              vehicle=len(names) - 1,
                                                              name=names[-1], tx=0))
        if round_ % 5 == 0:
            self.publish("control", self.control_pub, RunControl(
                mac=FAKE_TAG, state=RunControl.DONE, last_step=k, reason="forged"))
            self.publish("control", self.scenario_pub, Scenario(mac=FAKE_TAG, yaml="name: x\n"))
        for bad in (dict(sequence=2**40), dict(step=-5), dict(receiver=300), dict(kind=7)):
            self.publish("malformed", self.packet_pub, CoordinationPacket(
                mac=FAKE_TAG, sender=0, **{"step": k, "kind": 0, **bad}))
        junk = bytes((round_ * 37 + i * 11) % 256 for i in range(4 + round_ % 40))
        for pub in (self.packet_pub, self.status_pub, self.step_pub, self.ack_pub):
            self.publish("malformed", pub, b"\x00\x01\x00\x00" + bytes(FAKE_TAG) + junk)
        for kind in ("step", "delivery", "ack"):
            if len(self.genuine[kind]) > 10:
                self.publish("control_replay", self.pub_of(kind), self.genuine[kind][-10])

    def pub_of(self, kind: str):
        return {"step": self.step_pub, "delivery": self.inbox_pub, "ack": self.ack_pub}[kind]

    def publish(self, name: str, pub, msg) -> None:
        pub.publish(msg)
        self.sent[name] += 1


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--vehicles", nargs="+", required=True)
    p.add_argument("--from-step", type=int, default=100)
    p.add_argument("--seconds", type=float, default=8.0)
    p.add_argument("--replays", type=int, default=400, help="replayed packets in all")
    p.add_argument("--rounds", type=int, default=40)
    args = p.parse_args(argv)
    rclpy.init()
    rogue = Rogue(args.vehicles)
    loop = LeanLoop([rogue])
    deadline = time.monotonic() + 60.0
    while rogue.step < args.from_step and time.monotonic() < deadline:
        loop.spin_once(0.05)
    print(f"rogue: attacking from step {rogue.step}", file=sys.stderr, flush=True)
    period = args.seconds / args.rounds
    for round_ in range(args.rounds):
        rogue.attack(round_, max(1, args.replays // args.rounds))
        until = time.monotonic() + period
        while time.monotonic() < until:
            loop.spin_once(0.01)
    print("ATTACKS " + json.dumps(dict(rogue.sent)), flush=True)
    os._exit(0)         # no clean-up: its reliable writers may still hold samples nobody reads


if __name__ == "__main__":
    sys.exit(main())
