"""A helper node the `cpf` tool tests spawn (on the test's ROS domain).

    python tests/tools_publisher.py --node NAME
        [--pub TOPIC TYPE RATE [FIELDS_YAML]]...   publish TYPE on TOPIC at RATE Hz
        [--sub TOPIC TYPE]...                       subscribe (for subscriber counts)
        [--clock-factor F] [--clock-step S]         publish /clock, sim time F x wall
        [--dump FILE] [--use-sim-time]              write what the subscriptions get
        [--qos reliable|best_effort] [--count N]

- Publications: FIELDS_YAML (a YAML mapping, e.g. '{data: hello}') sets message fields; in a
  string field the text '{n}' is replaced by the message's index (0, 1, ...). Without
  --clock-factor the rate is in wall time. With it, the node publishes /clock itself: sim time
  advances by --clock-step every clock-step / F wall seconds, and each publication is made
  every 1/RATE s of *sim* time, right after the /clock message of that instant.
- --count N: stop each publication after N messages (the node stays up).
- --dump FILE: every message a subscription receives (and /clock, when subscribed) is appended
  to FILE as a JSON line {"topic", "data" (CDR bytes as hex), "now_ns"} — now_ns is the node's
  clock (sim time with --use-sim-time).
- Prints "READY" on stdout once every publisher and subscription exists.
"""
from __future__ import annotations

import argparse
import json
import sys
import time

import yaml

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from cpf_msgs_py.yaml_dump import get_message_class


def set_fields(msg, values: dict, n: int) -> None:
    for name, value in values.items():
        current = getattr(msg, name)
        if isinstance(value, dict):
            set_fields(current, value, n)
        elif isinstance(value, str):
            setattr(msg, name, value.replace("{n}", str(n)))
        elif isinstance(current, float):
            setattr(msg, name, float(value))
        else:
            setattr(msg, name, value)


def main(argv=None) -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--node", default="tools_publisher")
    p.add_argument("--pub", nargs="+", action="append", default=[],
                   metavar="TOPIC TYPE RATE [FIELDS]")
    p.add_argument("--sub", nargs=2, action="append", default=[], metavar=("TOPIC", "TYPE"))
    p.add_argument("--clock-factor", type=float, default=None)
    p.add_argument("--clock-step", type=float, default=0.01)
    p.add_argument("--dump", default=None)
    p.add_argument("--use-sim-time", action="store_true")
    p.add_argument("--qos", choices=("reliable", "best_effort"), default="reliable")
    p.add_argument("--count", type=int, default=None)
    args = p.parse_args(argv)

    rclpy.init()
    overrides = [Parameter("use_sim_time", Parameter.Type.BOOL, True)] if args.use_sim_time \
        else []
    node = Node(args.node, parameter_overrides=overrides)
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE
                     if args.qos == "reliable" else ReliabilityPolicy.BEST_EFFORT)

    pubs = []
    for spec in args.pub:
        topic, type_name, rate = spec[0], spec[1], float(spec[2])
        fields = yaml.safe_load(spec[3]) if len(spec) > 3 else {}
        cls = get_message_class(type_name)
        pubs.append({"pub": node.create_publisher(cls, topic, qos), "cls": cls,
                     "period": 1.0 / rate, "fields": fields or {}, "n": 0, "next": 0.0})

    dump = open(args.dump, "a", buffering=1) if args.dump else None

    def make_cb(topic):
        def cb(data: bytes):
            if dump is not None:
                dump.write(json.dumps({"topic": topic, "data": data.hex(),
                                       "now_ns": node.get_clock().now().nanoseconds}) + "\n")
        return cb

    sub_qos = QoSProfile(depth=1000, history=HistoryPolicy.KEEP_ALL,
                         reliability=ReliabilityPolicy.RELIABLE)
    for topic, type_name in args.sub:
        node.create_subscription(get_message_class(type_name), topic, make_cb(topic),
                                 sub_qos, raw=True)

    def publish(entry):
        if args.count is not None and entry["n"] >= args.count:
            return
        msg = entry["cls"]()
        set_fields(msg, entry["fields"], entry["n"])
        entry["pub"].publish(msg)
        entry["n"] += 1

    executor = SingleThreadedExecutor()
    executor.add_node(node)
    print("READY", flush=True)
    try:
        if args.clock_factor is None:
            start = time.monotonic()
            for e in pubs:
                e["next"] = start
            while rclpy.ok():
                now = time.monotonic()
                for e in pubs:
                    if now >= e["next"]:
                        publish(e)
                        e["next"] += e["period"]
                due = min((e["next"] for e in pubs), default=now + 0.1)
                executor.spin_once(timeout_sec=max(0.0, min(0.05, due - time.monotonic())))
        else:
            from rosgraph_msgs.msg import Clock

            clock_pub = node.create_publisher(Clock, "/clock", QoSProfile(depth=10))
            step_ns = round(args.clock_step * 1e9)
            wall_step = args.clock_step / args.clock_factor
            k = 0
            for e in pubs:
                e["next"] = 0
            wall_next = time.monotonic()
            while rclpy.ok():
                k += 1
                t_ns = k * step_ns
                clock_pub.publish(Clock(clock=rclpy.time.Time(nanoseconds=t_ns).to_msg()))
                for e in pubs:
                    if t_ns >= e["next"]:
                        publish(e)
                        e["next"] += round(e["period"] * 1e9)
                wall_next += wall_step
                while True:
                    left = wall_next - time.monotonic()
                    if left <= 0:
                        break
                    executor.spin_once(timeout_sec=left)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if dump is not None:
            dump.close()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
