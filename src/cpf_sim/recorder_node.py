"""The recorder node: every topic of the run into a rosbag2-layout MCAP recording.

    python -m cpf_sim.recorder_node --ros-args -p output:=run/recording \
        -p scenario_file:=run/scenario.yaml [-p base_dir:=scenarios] [-p quiet_s:=0.5]

* **What it records.** Every topic, as `ros2 bag record -a` does: the run's topics are known
  from the scenario (its vehicle names) and subscribed at start-up with the QoS the run uses
  (`cpf_msgs_py.topics`: lockstep topics RELIABLE + VOLATILE, latched ones TRANSIENT_LOCAL);
  every 0.5 s it looks for new topics and subscribes to them with the QoS the publishers offer
  (RELIABLE if all publishers are reliable, TRANSIENT_LOCAL if all are transient local, as
  rosbag2 adapts). Subscriptions are raw (CDR bytes are written as received, never
  deserialized) and KEEP_ALL. Each message is written with log_time = the middleware's
  receive time and publish_time = the publisher's source time (ns since the epoch); the
  channel's `offered_qos_profiles` are the publishers' QoS at the topic's first message.
* **Start-up handshake.** When every known topic has a matched publisher, it publishes
  Ack{step: -1, participant: "recorder"} on /cpf/ack (once the clock's subscription is matched).
* **End.** On RunControl DONE or ABORTED it keeps recording until no message has arrived for
  `quiet_s` seconds (/rosout and /parameter_events do not count) and, for DONE, until the
  status of the last step of every vehicle is in; then it closes the MCAP (summary section)
  and metadata.yaml and exits 0. If that takes more than `finish_timeout_s` it closes anyway
  and exits 1 naming what is missing. SIGINT / SIGTERM close a readable recording too (exit
  130). The file is flushed every `flush_s`, so even a killed recorder leaves a recording
  readable up to its last flush.
"""
from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from pathlib import Path

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message

from cpf_coordination.config import ConfigError
from cpf_msgs.msg import Ack, RunControl, VehicleStatus
from cpf_msgs_py import topics
from cpf_msgs_py.lean_node import LeanNode, run_node
from cpf_msgs_py.yaml_dump import MessageTypeError, get_message_class
from cpf_sim.recording.qos import offered_qos_yaml
from cpf_sim.recording.writer import BagWriter

CHATTY = frozenset({"/rosout", "/parameter_events"})   # do not delay the end of a recording


@dataclass
class _Topic:
    name: str
    type: str
    sub: object = None
    qos: QoSProfile | None = None
    channel: int = 0                 # MCAP channel id, 0 until the first message
    known: bool = False              # one of the run's topics (subscribed at start-up)
    last: bytes | None = None        # status topics: the last message received


def _qos(durability: DurabilityPolicy, reliability=ReliabilityPolicy.RELIABLE) -> QoSProfile:
    return QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=1000, reliability=reliability,
                      durability=durability)


class RecorderNode(LeanNode):
    def __init__(self):
        super().__init__("recorder")
        self.declare_parameter("output", "")
        self.declare_parameter("scenario_file", "")
        self.declare_parameter("base_dir", "")
        self.declare_parameter("quiet_s", 0.5)
        self.declare_parameter("poll_s", 0.5)
        self.declare_parameter("flush_s", 0.5)
        self.declare_parameter("finish_timeout_s", 30.0)
        output = self.get_parameter("output").value
        if not output:
            raise ConfigError(None, "output", output, "the bag directory to create")
        self.quiet_s = float(self.get_parameter("quiet_s").value)
        self.finish_timeout_s = float(self.get_parameter("finish_timeout_s").value)
        self.scenario = self._load_scenario()
        self.names = self.scenario.names if self.scenario is not None else []
        custom = {"cpf.recorder": "cpf_sim.recorder_node"}
        if self.scenario is not None:
            custom["cpf.scenario"] = self.scenario.name
            base = self.get_parameter("base_dir").value or str(
                Path(self.get_parameter("scenario_file").value).resolve().parent)
            custom["cpf.base_dir"] = str(Path(base).resolve())
        self.writer = BagWriter(output, custom_data=custom)
        try:
            self._setup()
        except BaseException:
            self.writer.close()
            raise

    def _setup(self):
        self.topics: dict[str, _Topic] = {}
        self.skipped: set[str] = set()
        self.ack_pub = self.create_publisher(Ack, topics.ACK, topics.lockstep_qos())
        latched = {topics.CONTROL, topics.SCENARIO} | {topics.path_topic(v) for v in self.names}
        self.status_topics = [topics.status_topic(v) for v in self.names]
        if self.scenario is not None:
            for name, type_name in topics.run_topics(self.names):
                self._subscribe(name, type_name, _qos(
                    DurabilityPolicy.TRANSIENT_LOCAL if name in latched
                    else DurabilityPolicy.VOLATILE), known=True)

        self.ready = False
        self.final: RunControl | None = None        # the RunControl DONE / ABORTED received
        self.final_at = 0.0
        self.exit_code: int | None = None           # set when the recording is finished
        self.end_reason = ""
        self.started = self._last_change = time.monotonic()
        self._last_count = 0
        self._last_report = 0.0
        self.poll_topics()
        self.create_timer(float(self.get_parameter("poll_s").value), self.poll_topics)
        self.create_timer(float(self.get_parameter("flush_s").value), self.writer.flush)
        self.create_timer(0.1, self.check)
        self.get_logger().info(f"recording to {self.writer.directory} "
                               f"({len(self.topics)} known topics)")

    def _load_scenario(self):
        file = self.get_parameter("scenario_file").value
        if not file:
            return None
        from cpf_sim.scenario import load_yaml, scenario_from_dict
        base = self.get_parameter("base_dir").value or str(Path(file).resolve().parent)
        return scenario_from_dict(load_yaml(Path(file)), file, Path(base))

    # -- subscriptions -----------------------------------------------------------------------
    def _subscribe(self, name: str, type_name: str, qos: QoSProfile, known: bool = False):
        cls = get_message_class(type_name)
        t = self.topics[name] = _Topic(name, type_name, qos=qos, known=known)
        if name == topics.CONTROL:
            callback = self._control_callback(t)
        elif name in self.status_topics:
            callback = self._status_callback(t)
        else:
            callback = self._callback(t)
        t.sub = self.create_subscription(cls, name, callback, qos, raw=True)

    def _callback(self, t: _Topic):
        write = self.writer.write
        open_channel = self._open_channel
        now = time.time_ns

        def on_message(data, info):
            stamp = info["received_timestamp"] or now()
            write(t.channel or open_channel(t), data, stamp, info["source_timestamp"] or stamp)
        return on_message

    def _status_callback(self, t: _Topic):
        plain = self._callback(t)

        def on_status(data, info):
            plain(data, info)
            t.last = data           # the recorder ends once every last status is in
        return on_status

    def _control_callback(self, t: _Topic):
        plain = self._callback(t)

        def on_control(data, info):
            plain(data, info)
            msg = deserialize_message(data, RunControl)
            if msg.state in (RunControl.DONE, RunControl.ABORTED) and self.final is None:
                self.final, self.final_at = msg, time.monotonic()
                state = "DONE" if msg.state == RunControl.DONE else "ABORTED"
                self.get_logger().info(f"run {state} at step {msg.last_step}"
                                       + (f": {msg.reason}" if msg.reason else "")
                                       + "; draining")
        return on_control

    def _open_channel(self, t: _Topic) -> int:
        """Register the topic's MCAP channel, with the QoS its publishers offer now."""
        infos = self.get_publishers_info_by_topic(t.name)
        profiles = [i.qos_profile for i in infos] or [t.qos]
        t.channel = self.writer.add_topic(t.name, t.type, offered_qos_yaml(profiles))
        return t.channel

    def _is_own(self, info) -> bool:
        return info.node_name == self.get_name() and info.node_namespace == self.get_namespace()

    def poll_topics(self):
        """Subscribe to every topic that appeared since the last poll (rosbag2's discovery)."""
        for name, types in self.get_topic_names_and_types():
            if name in self.topics or name in self.skipped:
                continue
            if any(part.startswith("_") for part in name.split("/")):
                self.skipped.add(name)              # hidden topics, as rosbag2 without -include
                continue
            infos = [i for i in self.get_publishers_info_by_topic(name) if not self._is_own(i)]
            if not infos:
                continue                            # nobody else publishes it (yet)
            if len(types) != 1:
                self.get_logger().warning(f"not recording {name}: it has several types "
                                          f"{types}")
                self.skipped.add(name)
                continue
            profiles = [i.qos_profile for i in infos]
            reliable = all(p.reliability == ReliabilityPolicy.RELIABLE for p in profiles)
            latched = all(p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in profiles)
            try:
                self._subscribe(name, types[0], _qos(
                    DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
                    ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT))
            except MessageTypeError as exc:
                self.get_logger().warning(f"not recording {name}: {exc}")
                self.skipped.add(name)
                continue
            self.get_logger().info(f"recording {name} ({types[0]})")

    # -- handshake and end -------------------------------------------------------------------
    def check(self):
        now = time.monotonic()
        if not self.ready:
            self._check_ready(now)
        count = self.writer.message_count - sum(
            self.writer.counts[t.channel - 1] for n, t in self.topics.items()
            if n in CHATTY and t.channel)
        if count != self._last_count:
            self._last_count, self._last_change = count, now
        if self.final is None or self.exit_code is not None:
            return
        missing = self._missing_statuses()
        quiet = now - self._last_change >= self.quiet_s
        if quiet and not missing:
            self._finish(0, "done" if self.final.state == RunControl.DONE else "aborted")
        elif now - self.final_at > self.finish_timeout_s:
            if missing:
                self.get_logger().error(
                    f"closing the recording {self.finish_timeout_s:g} s after the run ended "
                    f"without the last status of: {', '.join(missing)}")
                self._finish(1, "incomplete")
            else:
                self.get_logger().warning(f"closing the recording {self.finish_timeout_s:g} s "
                                          "after the run ended although messages still arrive")
                self._finish(0, "done" if self.final.state == RunControl.DONE else "aborted")

    def _check_ready(self, now: float):
        missing = [t.name for t in self.topics.values()
                   if t.known and t.sub.get_publisher_count() == 0]
        if not missing:
            subs = self.get_subscriptions_info_by_topic(topics.ACK)
            others = [i for i in subs if not self._is_own(i)]
            if others and self.ack_pub.get_subscription_count() >= len(subs):
                self.ack_pub.publish(Ack(step=topics.READY_STEP, participant=topics.RECORDER))
                self.ready = True
                self.get_logger().info(f"ready ({len(self.topics)} topics subscribed)")
                return
            missing = [f"a subscriber of {topics.ACK} (the clock)"]
        if now - self._last_report >= 5.0 and now - self.started >= 5.0:
            self._last_report = now
            self.get_logger().info("waiting for publishers of: " + ", ".join(missing))

    def _missing_statuses(self) -> list[str]:
        if self.final is None or self.final.state != RunControl.DONE:
            return []
        last = self.final.last_step
        if self.scenario is not None:
            last = min(last, self.scenario.n_steps - 1)
        out = []
        for name in self.status_topics:
            t = self.topics[name]
            step = deserialize_message(t.last, VehicleStatus).step if t.last else None
            if step is None or step < last:
                out.append(f"{name} (step {last}; last received: "
                           f"{'none' if step is None else step})")
        return out

    def _finish(self, code: int, reason: str):
        self.exit_code, self.end_reason = code, reason

    def exit_status(self) -> int | None:
        return self.exit_code

    def close(self, reason: str | None = None):
        """Finish the MCAP (summary) and metadata.yaml; idempotent."""
        if self.writer.closed:
            return
        self.writer.custom_data["cpf.end"] = reason or self.end_reason or "interrupted"
        self.writer.close()
        n = len([c for c in self.writer.counts if c])
        print(f"[recorder] {self.writer.message_count} messages on {n} topics -> "
              f"{self.writer.directory} ({self.writer.custom_data['cpf.end']})",
              file=sys.stderr, flush=True)


def main(argv=None) -> int:
    return run_node(RecorderNode, label="recorder", argv=argv, timeout_sec=0.1,
                    refused=(ConfigError, FileExistsError, MessageTypeError),
                    on_exit=RecorderNode.close)


if __name__ == "__main__":
    sys.exit(main())
