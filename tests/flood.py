"""A flooder on a run's ROS domain (spawned by tests/test_floods.py, and by hand to measure):

    python tests/flood.py --topic /cpf/step --type cpf_msgs/msg/Step --size 64 \
        --seconds 10 [--count 200000] [--from-step K] [--readers N] [--best-effort]
        [--latched] [--junk]

It waits until the run steps (K steps, from /cpf/step) and its writer has matched N readers
(a message written before a reader matched is never that reader's), then publishes junk of
`--size` bytes (a CDR header and bytes that are no tag of any key; for std_msgs/msg/String a
valid String of that size; for nav_msgs/msg/Odometry a valid odometry 1 km off, whatever the
size, unless `--junk`) on `--topic` as fast as it can, for at most `--seconds` and `--count`
messages, and prints "FLOOD <json: sent, readers, seconds, rate, all_acked>" on stdout
(all_acked: every reader took every message within 5 s of the end). Both bounds hold whatever
the run does.
"""
from __future__ import annotations

import argparse
import json
import os
import struct
import sys
import time

import rclpy
from cpf_msgs.msg import Step
from rclpy._rclpy_pybind11 import RCLError
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import ReliabilityPolicy

from cpf_msgs_py import topics
from cpf_msgs_py.yaml_dump import get_message_class
from cpf_sim.ros.runtime import LeanLoop


def junk(type_name: str, size: int, filler: bool = False) -> bytes:
    """`size` bytes of the type's wire form: a String's, else a CDR header and filler."""
    if type_name == "nav_msgs/msg/Odometry" and not filler:
        from nav_msgs.msg import Odometry
        from rclpy.serialization import serialize_message
        forged = Odometry(child_frame_id="forged")
        forged.pose.pose.position.x = 1000.0
        return serialize_message(forged)
    if type_name == "std_msgs/msg/String" and not filler:
        text = b"x" * max(0, size - 9)
        return b"\x00\x01\x00\x00" + struct.pack("<I", len(text) + 1) + text + b"\0"
    return b"\x00\x01\x00\x00" + bytes((i * 131 + 7) % 251 for i in range(max(0, size - 4)))


class Flooder(Node):
    def __init__(self, topic: str, type_name: str, best_effort: bool, latched: bool):
        super().__init__("flooder", start_parameter_services=False)
        # a latched topic's readers (transient local) match only a transient-local writer
        qos = topics.latched_qos() if latched else topics.lockstep_qos()
        if best_effort:
            qos.reliability = ReliabilityPolicy.BEST_EFFORT
        self.pub = self.create_publisher(get_message_class(type_name), topic, qos)
        self.step = -1
        self.create_subscription(Step, topics.STEP, self.on_step, topics.lockstep_qos(),
                                 raw=True)

    def on_step(self, data: bytes) -> None:
        if len(data) >= 20:          # int64 step after the CDR header and the 8 tag bytes
            self.step = max(self.step, struct.unpack_from("<q", data, 12)[0])


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--topic", required=True)
    p.add_argument("--type", default="cpf_msgs/msg/Step")
    p.add_argument("--size", type=int, default=64, help="bytes per message")
    p.add_argument("--seconds", type=float, default=10.0)
    p.add_argument("--count", type=int, default=10**6, help="messages at most")
    p.add_argument("--from-step", type=int, default=50)
    p.add_argument("--readers", type=int, default=0, help="matched readers to wait for")
    p.add_argument("--best-effort", action="store_true")
    p.add_argument("--latched", action="store_true", help="a latched topic's writer QoS")
    p.add_argument("--junk", action="store_true", help="filler bytes whatever the type")
    args = p.parse_args(argv)
    rclpy.init()
    node = Flooder(args.topic, args.type, args.best_effort, args.latched)
    loop = LeanLoop([node])
    deadline = time.monotonic() + 120.0
    while (node.step < args.from_step or node.pub.get_subscription_count() < args.readers) \
            and time.monotonic() < deadline:
        loop.spin_once(0.05)
    data = junk(args.type, args.size, args.junk)
    readers = node.pub.get_subscription_count()
    print(f"flood: {args.topic} from step {node.step}, {readers} readers", file=sys.stderr,
          flush=True)
    start = time.monotonic()
    until, sent, blocked = start + args.seconds, 0, 0
    while sent < args.count and time.monotonic() < until:
        try:
            node.pub.publish(data)
            sent += 1
        except RCLError:          # a full reader queue blocked the reliable writer too long
            blocked += 1
    took = time.monotonic() - start
    # what is still in its writer's history would die with it: give the readers 5 s more
    acked = node.pub.wait_for_all_acked(Duration(seconds=5.0))
    print("FLOOD " + json.dumps({"sent": sent, "readers": readers, "blocked": blocked,
                                 "seconds": round(took, 3), "rate": round(sent / took),
                                 "all_acked": acked}), flush=True)
    os._exit(0)         # no clean-up: its reliable writer may still hold samples nobody reads


if __name__ == "__main__":
    sys.exit(main())
