"""A forger on a run's ROS domain (spawned by tests/test_faults.py and tests/test_trust.py):

    python tests/rogue.py --vehicles auv1 auv2 auv3 --from-step K --seconds S [--replays N]
        [--seams] [--holder HOST.keys] [--other-run RECORDING]

It reads the run (nothing on the wire is secret), and from step K on it plays every attack of
the authentication tests, each a few times, against the live run. Holding no key:

- spoof: a packet on /auv1/packets from auv1, step now + 20, sequence 1e9, γ = 1e6;
- next_sequence: the last genuine auv1 packet with the next sequence and γ changed (old tag);
- replay: genuine auv1 packets published again, byte for byte (N of them in all);
- delivery: a forged Delivery for the next step on /auv2/inbox, holding the spoofed packet;
- step: forged Steps for the next step, one with vehicles = ["evil"];
- ack: an Ack spray naming the relay and every vehicle for the current and next steps;
- status: a forged VehicleStatus for auv3, step now + 30 with tx = 0, on /auv3/status (where
  an async run's vehicle writes it) and in a StatusBatch on /cpf/statuses (a lockstep run's);
- control: a forged RunControl DONE, and a forged scenario (latched topics);
- control_replay: genuine Step, Delivery and Ack messages published again, byte for byte;
- malformed: packets with no wire form (sequence 2^40, step -5, receiver 300, kind 7), and
  bytes that are no message at all on the packets, status, statuses, step and ack topics.

With --seams, genuine messages moved across the seams between types, topics and runs:
- confusion: a genuine Step, status and Ack republished on /cpf/control, a Step with zero
  padding on /auv1/status, the run's latched RunControl on /cpf/scenario;
- cross_topic: /auv2/inbox traffic on /auv3/inbox and back, auv1's statuses on /auv2/status;
- other_run (--other-run RECORDING, a run with the same --keys): that run's DONE, its Steps
  and auv1's packets, byte for byte.

With --holder FILE (auv1's host key file: a compromised vehicle), messages that auv1 may not
send, tagged with every key it holds and the run's nonce (read from /cpf/scenario):
- holder: auv2's packets (γ = 1e6), a Step, a RunControl DONE, a Delivery to auv2 holding the
  forged packet, the relay's Ack, auv2's status (`forge`).

Prints "ATTACKS <json of how many of each it sent>" on stdout when it is done.
"""
from __future__ import annotations

import argparse
import contextlib
import json
import os
import struct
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
    StatusBatch,
    Step,
    VehicleStatus,
)
from rclpy.node import Node
from rclpy.serialization import deserialize_message, serialize_message

from cpf_coordination.auth import KeySet
from cpf_coordination.packets import Kind, Packet
from cpf_msgs_py import topics
from cpf_msgs_py.convert import packet_to_msg
from cpf_msgs_py.signing import BASE, Trust, sign_packet
from cpf_msgs_py.status_batch import batch_pieces, batch_to_cdr
from cpf_msgs_py.status_cdr import status_head
from cpf_sim.ros.runtime import LeanLoop

FAKE_TAG = [0xDE, 0xAD, 0xBE, 0xEF, 0, 1, 2, 3]


def as_status_of(data: bytes, vehicle: int) -> bytes:
    """`data` (zero-padded to a status head's length) with the head's vehicle index made
    `vehicle`: a StatusBatch piece that claims to be that vehicle's status."""
    end = 12 + struct.calcsize("<qQQdd3d4d3di")      # the head of status_cdr.status_head
    out = bytearray(data) + bytes(max(0, end - len(data)))
    struct.pack_into("<i", out, end - 4, vehicle)
    return bytes(out)


def forge(msg, topic: str, key: bytes, run: tuple[list[str], bytes], sender: str = BASE,
          spare: str | None = None) -> bytes:
    """`msg` tagged as `sender` tags it on `topic`, but with `key` (the one key a compromised
    vehicle's host holds) in every tag: the base's, every link tag but `spare`'s (the holder's
    own vehicle, which would accept it: the holder is that vehicle). `run`: its vehicles'
    names and its nonce."""
    names, nonce = run
    keys = {n: bytes(32) if n == spare else key for n in names}
    return Trust(KeySet(key, keys, nonce), names).seal(msg, topic, sender)


def forge_packet(packet: Packet, step: int, key: bytes, nonce: bytes) -> CoordinationPacket:
    """`packet` sent at `step` as a message tagged with `key` (not its sender's) in run
    `nonce`."""
    msg = packet_to_msg(packet, step)
    sign_packet(msg, packet, key, nonce)
    return msg


def spoofed(sender: int, k: int, dt: float, sequence: int) -> Packet:
    """A DATA packet of vehicle `sender` at step k claiming γ = 1e6."""
    return Packet(sender=sender, receiver=-1, kind=Kind.DATA, stamp=k * dt, sequence=sequence,
                  gamma=1e6, gamma_dot=0.0, v_r=0.0, v_tilde=0.0, omega_bar=0.0)


class Rogue(Node):
    """Listens to the run like any participant, and publishes what it must not."""

    def __init__(self, vehicles: list[str]):
        super().__init__("rogue", start_parameter_services=False)
        self.vehicles, self.step, self.sent = vehicles, -1, Counter()
        self.genuine: dict[str, list[bytes]] = {
            "packet": [], "step": [], "delivery": [], "ack": [], "status": [], "control": [],
            "scenario": [], "delivery3": []}
        self.own: set[bytes] = set()              # what it published (heard back)
        self.pubs: dict[str, object] = {}
        lockstep, latched = topics.lockstep_qos(), topics.latched_qos()
        first, second, third = vehicles[0], vehicles[1], vehicles[-1]
        self.packet_pub = self.create_publisher(CoordinationPacket, topics.packets_topic(first),
                                                lockstep)
        self.inbox_pub = self.create_publisher(Delivery, topics.inbox_topic(second), lockstep)
        self.status_pub = self.create_publisher(VehicleStatus, topics.status_topic(third),
                                                lockstep)
        self.batch_pub = self.create_publisher(StatusBatch, topics.STATUSES, lockstep)
        self.step_pub = self.create_publisher(Step, topics.STEP, lockstep)
        self.ack_pub = self.create_publisher(Ack, topics.ACK, lockstep)
        self.control_pub = self.create_publisher(RunControl, topics.CONTROL, latched)
        self.scenario_pub = self.create_publisher(Scenario, topics.SCENARIO, latched)
        # it reads best effort: a reliable reader that dies holds a KEEP_ALL writer's samples
        # until its lease ends, and after 5000 of them the writer, and the run, fails
        watch = topics.watching_qos(latched=False)
        self.create_subscription(Step, topics.STEP, self.on_step, watch, raw=True)
        self.create_subscription(CoordinationPacket, topics.packets_topic(first),
                                 lambda b: self.keep("packet", b), watch, raw=True)
        self.create_subscription(Delivery, topics.inbox_topic(second),
                                 lambda b: self.keep("delivery", b), watch, raw=True)
        self.create_subscription(Ack, topics.ACK, lambda b: self.keep("ack", b), watch,
                                 raw=True)
        self.create_subscription(VehicleStatus, topics.status_topic(first), self.on_status,
                                 watch, raw=True)
        self.create_subscription(StatusBatch, topics.STATUSES, self.on_batch, watch,
                                 raw=True)
        for kind, cls, topic, qos in [
                ("delivery3", Delivery, topics.inbox_topic(third), watch),
                ("control", RunControl, topics.CONTROL, latched),
                ("scenario", Scenario, topics.SCENARIO, latched)]:
            self.create_subscription(cls, topic, lambda b, kind=kind: self.keep(kind, b), qos,
                                     raw=True)

    def pub(self, topic: str, cls):
        """A publisher of `cls` on `topic` (latched on the latched topics), made once."""
        if topic not in self.pubs:
            qos = topics.latched_qos() if topic in (topics.CONTROL, topics.SCENARIO) \
                else topics.lockstep_qos()
            self.pubs[topic] = self.create_publisher(cls, topic, qos)
        return self.pubs[topic]

    def on_step(self, data: bytes) -> None:
        if self.keep("step", data):
            self.step = max(self.step, deserialize_message(data, Step).step)

    def on_status(self, data: bytes) -> None:
        # an async run publishes one Step, its start: how far it is, from the first vehicle
        if self.keep("status", data):
            with contextlib.suppress(ValueError):
                self.step = max(self.step, status_head(data).step)

    def on_batch(self, data: bytes) -> None:
        """A lockstep run's statuses: the first vehicle's, as if read on its /<v>/status."""
        if bytes(data) in self.own:          # its own batch, heard back
            return
        with contextlib.suppress(ValueError):
            for piece in batch_pieces(data, len(self.vehicles)):
                if status_head(piece).vehicle == 0:
                    self.on_status(piece)

    def keep(self, kind: str, data: bytes) -> bool:
        """Keep a genuine message (not one of its own, heard back) to replay it later."""
        own = len(data) < 12 or list(data[4:12]) == FAKE_TAG or data[4:12] == b"\x00" * 8 \
            or bytes(data) in self.own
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
        forged = VehicleStatus(mac=FAKE_TAG, step=k + 30, vehicle=len(names) - 1,
                               name=names[-1], tx=0)
        self.publish("status", self.status_pub, forged)
        self.publish("status", self.batch_pub, batch_to_cdr([serialize_message(forged)]))
        if round_ % 5 == 0:
            self.publish("control", self.control_pub, RunControl(
                mac=FAKE_TAG, state=RunControl.DONE, last_step=k, reason="forged"))
            self.publish("control", self.scenario_pub, Scenario(mac=FAKE_TAG, yaml="name: x\n"))
        for bad in (dict(sequence=2**40), dict(step=-5), dict(receiver=300), dict(kind=7)):
            self.publish("malformed", self.packet_pub, CoordinationPacket(
                mac=FAKE_TAG, sender=0, **{"step": k, "kind": 0, **bad}))
        junk = bytes((round_ * 37 + i * 11) % 256 for i in range(4 + round_ % 40))
        for pub in (self.packet_pub, self.status_pub, self.batch_pub, self.step_pub,
                    self.ack_pub):
            self.publish("malformed", pub, b"\x00\x01\x00\x00" + bytes(FAKE_TAG) + junk)
        for kind in ("step", "delivery", "ack"):
            if len(self.genuine[kind]) > 10:
                self.publish("control_replay", self.pub_of(kind), self.genuine[kind][-10])

    def pub_of(self, kind: str):
        return {"step": self.step_pub, "delivery": self.inbox_pub, "ack": self.ack_pub}[kind]

    def publish(self, name: str, pub, msg) -> None:
        pub.publish(msg)
        if isinstance(msg, bytes):
            self.own.add(msg)
        self.sent[name] += 1

    def seams(self) -> None:
        """Genuine messages of this run across types and topics."""
        g, (first, second, third) = self.genuine, self.vehicles[:2] + self.vehicles[-1:]
        control = self.pub(topics.CONTROL, RunControl)
        for kind in ("step", "status", "ack"):
            if g[kind]:
                self.publish("confusion", control, g[kind][-1])
        if g["step"]:
            padded = g["step"][-1] + bytes(8)
            self.publish("confusion", self.pub(topics.status_topic(first), VehicleStatus),
                         padded)
            self.publish("confusion", self.batch_pub, batch_to_cdr([as_status_of(padded, 0)]))
        if g["control"]:
            self.publish("confusion", self.pub(topics.SCENARIO, Scenario), g["control"][-1])
        for kind, to in (("delivery", third), ("delivery3", second)):
            if g[kind]:
                self.publish("cross_topic", self.pub(topics.inbox_topic(to), Delivery),
                             g[kind][-1])
        if g["status"]:
            self.publish("cross_topic", self.pub(topics.status_topic(second), VehicleStatus),
                         g["status"][-1])
            self.publish("cross_topic", self.batch_pub,
                         batch_to_cdr([as_status_of(g["status"][-1], 1)]))

    def run_facts(self) -> tuple[bytes, int] | None:
        """(the run's nonce, its last step), read from its latched scenario and control."""
        if not (self.genuine["scenario"] and self.genuine["control"]):
            return None
        nonce = bytes(deserialize_message(self.genuine["scenario"][0], Scenario).nonce)
        return nonce, deserialize_message(self.genuine["control"][0], RunControl).last_step

    def holder(self, key: bytes, round_: int, dt: float) -> None:
        """What a holder of auv1's key cannot make anyone accept (see the module's help)."""
        facts = self.run_facts()
        if facts is None:
            return
        (nonce, last), k, names = facts, self.step, self.vehicles
        second = names[1]
        packet = forge_packet(spoofed(1, k, dt, 10**6 + round_), k, key, nonce)
        self.publish("holder", self.pub(topics.packets_topic(second), CoordinationPacket),
                     packet)
        forged = [
            (topics.STEP, Step(step=k + 1, t=(k + 1) * dt, vehicles=names,
                               inbox_counts=[0] * len(names)), BASE),
            (topics.CONTROL, RunControl(state=RunControl.DONE, last_step=last), BASE),
            (topics.inbox_topic(second), Delivery(vehicle=second, step=k + 1,
                                                  packets=[packet]), BASE),
            (topics.ACK, Ack(step=k, participant=topics.RELAY, vehicles=names,
                             deliveries=[0] * len(names)), BASE),
            (topics.status_topic(second), VehicleStatus(step=k + 1, vehicle=1, name=second),
             second)]
        for topic, msg, sender in forged:
            data = forge(msg, topic, key, (names, nonce), sender, spare=names[0])
            self.publish("holder", self.pub(topic, type(msg)), data)
            if isinstance(msg, VehicleStatus):
                self.publish("holder", self.batch_pub, batch_to_cdr([data]))

    def other_run(self, recorded: dict[str, dict[int, bytes]]) -> None:
        """Another run's genuine messages (same keys): its end, and its next Step, Deliveries
        and auv1 packets, byte for byte."""
        k, first, second = self.step, self.vehicles[0], self.vehicles[1]
        if topics.CONTROL in recorded:
            done = max(recorded[topics.CONTROL])
            self.publish("other_run", self.pub(topics.CONTROL, RunControl),
                         recorded[topics.CONTROL][done])
        for topic, cls in ((topics.STEP, Step), (topics.inbox_topic(second), Delivery),
                           (topics.packets_topic(first), CoordinationPacket)):
            for step in range(k, k + 3):
                if step in recorded.get(topic, {}):
                    self.publish("other_run", self.pub(topic, cls), recorded[topic][step])


def load_other_run(recording: str) -> dict[str, dict[int, bytes]]:
    """Topic -> step -> the genuine message of another run's recording (the last per step;
    /cpf/control by state)."""
    from cpf_sim.recording.reader import iter_messages
    classes = {topics.STEP: Step, topics.CONTROL: RunControl}
    out: dict[str, dict[int, bytes]] = {}
    for topic, _type, _t, data in iter_messages(recording):
        cls = classes.get(topic) or (Delivery if topic.endswith("/inbox") else
                                     CoordinationPacket if topic.endswith("/packets") else None)
        if cls is None or topic.startswith(topics.REJECTED):
            continue
        msg = deserialize_message(data, cls)
        out.setdefault(topic, {})[msg.state if cls is RunControl else msg.step] = bytes(data)
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--vehicles", nargs="+", required=True)
    p.add_argument("--from-step", type=int, default=100)
    p.add_argument("--seconds", type=float, default=8.0)
    p.add_argument("--replays", type=int, default=400, help="replayed packets in all")
    p.add_argument("--rounds", type=int, default=40)
    p.add_argument("--seams", action="store_true")
    p.add_argument("--holder", metavar="HOST.keys", help="a compromised vehicle's key file")
    p.add_argument("--other-run", metavar="RECORDING", dest="other_run")
    p.add_argument("--dt", type=float, default=0.05)
    args = p.parse_args(argv)
    key = None
    if args.holder:
        from cpf_sim.keys.key_file import read_keys
        key = read_keys(args.holder, args.vehicles[:1]).vehicles[args.vehicles[0]]
    recorded = load_other_run(args.other_run) if args.other_run else None
    rclpy.init()
    rogue = Rogue(args.vehicles)
    loop = LeanLoop([rogue])
    deadline = time.monotonic() + 60.0
    # from step K, once its writers of the run's own topics matched the run's readers (the
    # relay or a vehicle or the clock, and the recorder): what a writer sends before a reader
    # matched it never reaches that reader; once it holds a round's genuine packets to replay
    # (a forger that joins late hears the first vehicle's packets late); and, as a holder, the
    # run's nonce (its latched scenario, which discovery may bring late on a busy machine)
    writers = (rogue.packet_pub, rogue.inbox_pub, rogue.step_pub, rogue.ack_pub)
    per_round = max(1, args.replays // args.rounds)
    while (rogue.step < args.from_step or any(w.get_subscription_count() < 2 for w in writers)
           or len(rogue.genuine["packet"]) < per_round
           or key is not None and rogue.run_facts() is None) and time.monotonic() < deadline:
        loop.spin_once(0.05)
    print(f"rogue: attacking from step {rogue.step}", file=sys.stderr, flush=True)
    period = args.seconds / args.rounds
    for round_ in range(args.rounds):
        rogue.attack(round_, per_round)
        if args.seams:
            rogue.seams()
        if key is not None:
            rogue.holder(key, round_, args.dt)
        if recorded is not None:
            rogue.other_run(recorded)
        until = time.monotonic() + period
        while time.monotonic() < until:
            loop.spin_once(0.01)
    print("ATTACKS " + json.dumps(dict(rogue.sent)), flush=True)
    os._exit(0)         # no clean-up: its reliable writers may still hold samples nobody reads


if __name__ == "__main__":
    sys.exit(main())
