"""The recorder node: the run's topics into a rosbag2-layout MCAP recording; what it records,
with which QoS, what it stores of what it refuses, and when it ends: docs/architecture.md,
"The recorder".

    python -m cpf_sim.ros.recorder --ros-args -p output:=run/recording \
        -p scenario_file:=run/scenario.yaml [-p base_dir:=scenarios] [-p quiet_s:=0.5]
"""
from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from cpf_msgs.msg import Ack, RunControl
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.serialization import deserialize_message

from cpf_coordination.config import ConfigError
from cpf_msgs_py import topics
from cpf_msgs_py.signing import BASE
from cpf_msgs_py.status_batch import batch_statuses
from cpf_msgs_py.status_cdr import status_head, status_odometry_cdr
from cpf_msgs_py.yaml_dump import MessageTypeError, get_message_class
from cpf_sim.keys.key_file import read_keys
from cpf_sim.modes import ExitStatus
from cpf_sim.recording.qos import offered_qos_yaml
from cpf_sim.recording.writer import BagWriter
from cpf_sim.scenario.definition import load_run_scenario

from .participant import ReadinessGate, Requirement
from .record_bounds import FloodMeter, StorageBound, bound_text
from .record_checks import REPEAT, RecordingChecks, RecordingProgress
from .runtime import Process, run_process

UNVERIFIED = "unverified"    # the StorageBound kind of the unsigned viewer topics
ODOMETRY_MAX = 4096          # bytes: an odometry message is ~0.7 KiB; a larger one is no allowance
# at most one wake-up every GATHER_S s: the run may go RECORDER_WINDOW steps ahead of the
# recording, so taking a few steps' messages at once delays nothing, and costs a fraction of
# waking for each (docs/design.md, D38)
GATHER_S = 0.01


@dataclass
class _Topic:
    name: str
    type: str
    sub: object = None
    qos: QoSProfile | None = None
    channel: int = 0                 # MCAP channel id, 0 until the first message
    last: bytes | None = None        # status topics: the last genuine message received
    on_genuine: object = None        # called with each message that passes the run's rules
    callback: object = None          # what its subscription calls: (data, info)


class RecorderNode(Node):
    """The run's topics into one rosbag2-layout MCAP recording."""

    def __init__(self):
        super().__init__("recorder", start_parameter_services=False)
        output = self.declare_parameter("output", "").value
        if not output:
            raise ConfigError(None, "output", output, "the bag directory to create")
        file = self.declare_parameter("scenario_file", "").value
        if not file:
            raise ConfigError(None, "scenario_file", file, "the run's scenario (its topics)")
        base_dir = self.declare_parameter("base_dir", "").value
        self.quiet_s = float(self.declare_parameter("quiet_s", 0.5).value)
        self.finish_timeout_s = float(self.declare_parameter("finish_timeout_s", 30.0).value)
        flush_s = float(self.declare_parameter("flush_s", 0.5).value)
        # writers of /cpf/statuses (lockstep: one per vehicle process); 0: an async run
        self.status_batches = int(self.declare_parameter("status_batches", 0).value)
        self.scenario = load_run_scenario(file, base_dir)
        keys_file = self.declare_parameter("keys_file", "").value
        self.names = self.scenario.names
        self.keys = read_keys(keys_file, self.names, base=True) if keys_file else None
        self.checks = RecordingChecks(self.names, self.scenario.dt, self.keys,
                                      self.scenario.n_steps - 1)
        self.bound, self.floods = StorageBound(), FloodMeter()
        base = base_dir or str(Path(file).resolve().parent)
        custom = {"cpf.recorder": "cpf_sim.ros.recorder", "cpf.scenario": self.scenario.name,
                  "cpf.base_dir": str(Path(base).resolve()), "cpf.storage_bound": bound_text()}
        self.writer = BagWriter(output, custom_data=custom)
        try:
            self._setup(flush_s)
        except BaseException:
            self.writer.close()
            raise

    def _setup(self, flush_s: float):
        self.topics: dict[str, _Topic] = {}
        self.steps = 0                              # genuine Steps received
        self.flooding: list[tuple[str, int]] = []   # (topic, refused messages/s) now
        latched = {topics.CONTROL, topics.SCENARIO} | {topics.path_topic(v) for v in self.names}
        self.status_topics = [topics.status_topic(v) for v in self.names]
        self.vehicle_of = {topics.status_topic(v): v for v in self.names}
        self.vehicle_of.update({topics.packets_topic(v): v for v in self.names})
        self.progress, self.reported = RecordingProgress(self.names), -1
        self.acks_sent = 0
        self.ack_pub = self.create_publisher(Ack, topics.ACK, topics.lockstep_qos())
        self.viewer = set().union(*(topics.viewer_topics(v) for v in self.names), {topics.TF})
        # /tf: one transform per odometry of each external plant (cpf_sim.ros.plant)
        self.plants = sum(self.scenario.plant(i) is not None for i in range(len(self.names)))
        # lockstep: the odometry of a vehicle's own plant, written from its status (D40)
        self.odometry_of = {topics.status_topic(v): topics.odom_topic(v) for i, v in
                            enumerate(self.names if self.status_batches else ())
                            if self.scenario.plant(i) is None}
        self.odom_every = topics.odom_every(self.scenario.dt)
        for name, type_name in topics.run_topics(self.names, tf=self.plants > 0):
            self._subscribe(name, type_name, topics.recording_qos(latched=name in latched))
        self.final: RunControl | None = None        # the RunControl DONE / ABORTED received
        self.final_at = 0.0
        self.exit_code: int | None = None           # set when the recording is finished
        self.end_reason = ""
        self._last_change = time.monotonic()
        self._last_count = 0
        self.create_timer(flush_s, self.writer.flush)
        self.create_timer(0.1, self.check)
        self.create_timer(0.05, self.report_progress)
        self.create_timer(1.0, self.report_floods)
        self.get_logger().info(f"recording to {self.writer.directory} "
                               f"({len(self.topics)} topics)")

    def needed(self) -> list[Requirement]:
        """A writer on every run topic but /tf (a robot's driver or a simulator in place of the
        plant node may publish none), and the clock's Ack reader in the graph."""
        out = [Requirement(f"a writer of {t.name}", t.sub.get_publisher_count, 1)
               for t in self.topics.values() if t.sub is not None
               and t.name not in (topics.TF, topics.STATUSES)]
        if self.status_batches:
            out.append(Requirement(f"{self.status_batches} writers of {topics.STATUSES}",
                                   self.topics[topics.STATUSES].sub.get_publisher_count,
                                   self.status_batches))
        out.append(Requirement(f"a subscriber of {topics.ACK} (the clock)",
                               lambda: len(self.ack_readers(others_only=True)), 1))
        return out

    def ack_readers(self, others_only: bool = False) -> list:
        infos = self.get_subscriptions_info_by_topic(topics.ACK)
        return [i for i in infos if not (others_only and self._is_own(i))]

    # -- subscriptions -----------------------------------------------------------------------
    def _subscribe(self, name: str, type_name: str, qos: QoSProfile):
        cls = get_message_class(type_name)
        t = self.topics[name] = _Topic(name, type_name, qos=qos)
        vehicle = self.vehicle_of.get(name)
        if name == topics.STEP:
            t.on_genuine = self._on_step
        elif name == topics.CONTROL:
            t.on_genuine = self._on_control
        elif name in self.status_topics:
            t.on_genuine = lambda data, t=t, v=vehicle: self._on_status(t, v, data)
        elif vehicle is not None:                                       # its packets
            t.on_genuine = lambda data, v=vehicle: self.progress.packet(v)
        if name == topics.STATUSES:
            callback = self._batch_callback(t)
        elif name in self.viewer:
            callback = self._viewer_callback(t)
        else:
            callback = self._callback(t)
        t.callback = callback
        # lockstep: statuses come in batches, odometry is written from them; a reader of either
        # topic would make every vehicle write it (it does while they are read, for tools)
        if not (self.status_batches and name in self.status_topics
                or name in self.odometry_of.values()):
            t.sub = self.create_subscription(cls, name, callback, qos, raw=True)

    def _callback(self, t: _Topic):
        """Write every genuine message; one that fails the run's rules (a forged or replayed
        one) is counted, and stored within the bound under `/cpf/rejected/<reason><topic>`, so
        the run's own topics hold only genuine ones. Repeats are stored within the bound."""
        write, open_channel, now = self.writer.write, self._open_channel, time.time_ns
        check, keep, count = self.checks.checker(t.name), self.bound.keep, self.floods.count

        def on_message(data, info):
            verdict = check(data) if check is not None else ""
            target = t
            if verdict == REPEAT:
                if not keep(REPEAT, t.name, len(data)):
                    return
            elif verdict:
                count(t.name)
                if not keep(verdict, t.name, len(data)):
                    return
                target = self._filed(f"{topics.REJECTED}/{verdict}", t)
            stamp = info["received_timestamp"] or now()
            write(target.channel or open_channel(target), data, stamp,
                  info["source_timestamp"] or stamp)
            if not verdict and t.on_genuine is not None:
                t.on_genuine(data)
        return on_message

    def _batch_callback(self, t: _Topic):
        """A vehicle process's StatusBatch: each piece goes to the status topic of the vehicle
        its head names, as if it came on `/<v>/status` (the same checks and channel); a batch
        that is not one, or a piece of no vehicle, is refused, counted and filed (bounded)."""
        write, open_channel, now = self.writer.write, self._open_channel, time.time_ns
        keep, count, most = self.bound.keep, self.floods.count, len(self.names)
        topic_of, status_topics = self.topics, self.status_topics     # those made after it

        def refuse(data, info):
            count(t.name)
            if keep("malformed", t.name, len(data)):
                target = self._filed(f"{topics.REJECTED}/malformed", t)
                stamp = info["received_timestamp"] or now()
                write(target.channel or open_channel(target), data, stamp,
                      info["source_timestamp"] or stamp)

        def on_message(data, info):
            try:
                statuses = batch_statuses(data, most)
            except ValueError:
                return refuse(data, info)
            for i, piece in statuses:
                if i >= 0:
                    topic_of[status_topics[i]].callback(piece, info)
                else:
                    refuse(piece, info)
        return on_message

    def _viewer_callback(self, t: _Topic):
        """An unsigned viewer topic: stored apart, under `/cpf/unverified<topic>` (nothing can
        tell a forged message there), as many as the run publishes, then within the bound:
        an odometry per step begun and, on /tf, one per step and external plant."""
        write, open_channel, now, keep = (self.writer.write, self._open_channel, time.time_ns,
                                          self.bound.keep)
        target = self._filed(topics.UNVERIFIED, t)
        per_step = {"nav_msgs/msg/Odometry": 1, topics.TF_TYPE: self.plants}.get(t.type, 0)

        def on_message(data, info):
            # steps begun: Steps received (lockstep), or statuses recorded (an async run
            # publishes one Step, its start)
            steps = max(self.steps, self.progress.step + 1)
            allowance = ((steps + 1) * per_step if len(data) <= ODOMETRY_MAX else 0) \
                if per_step else 1
            if keep(UNVERIFIED, t.name, len(data), allowance):
                stamp = info["received_timestamp"] or now()
                write(target.channel or open_channel(target), data, stamp,
                      info["source_timestamp"] or stamp)
        return on_message

    def _filed(self, prefix: str, t: _Topic) -> _Topic:
        name = f"{prefix}{t.name}"
        if name not in self.topics:
            self.topics[name] = _Topic(name, t.type, qos=t.qos)
        return self.topics[name]

    def _on_step(self, _data: bytes) -> None:
        self.steps += 1

    def _on_status(self, t: _Topic, vehicle: str, data: bytes) -> None:
        odom = self.odometry_of.get(t.name)
        try:                                    # decoding every status would cost the run
            head = status_head(data)            # and the odometry the vehicle's bytes (D40)
            odometry = status_odometry_cdr(data, vehicle) \
                if odom is not None and head.step % self.odom_every == 0 else None
        except ValueError:                      # only unchecked (no keys): not a status
            return
        t.last = data                           # the end needs the last one
        self.progress.status(vehicle, head.step, head.tx + head.echoes)
        if odometry is not None:
            now, target = time.time_ns(), self.topics[odom]
            self.writer.write(target.channel or self._open_channel(target), odometry, now, now)

    def report_progress(self) -> None:
        """Ack{step: the last step recorded completely, participant: recorder} whenever it
        advanced: the clock keeps the run within a window of it (a slow recorder slows the
        run), and ends the run only once the recording holds its last step."""
        step = self.progress.step
        if step > self.reported and self.keys is not None:
            self.reported = step
            self._ack()

    def report_floods(self) -> None:
        """Once a second: the topics on which refused messages pour in, logged, and told to
        the clock in an Ack of the step already acked (`vehicles`: the topics, `deliveries`:
        refused messages per second), so that a run they stall names them."""
        floods = self.floods.floods(time.monotonic())
        if floods:
            self.get_logger().warning("refused messages pour in: " + ", ".join(
                f"{rate:,}/s on {topic}" for topic, rate in floods))
        was, self.flooding = self.flooding, floods
        if (floods or was) and self.reported >= 0 and self.keys is not None:
            self._ack()                  # (and once more when it is over)

    def _ack(self) -> None:
        self.acks_sent += 1              # no two Acks alike
        self.ack_pub.publish(self.checks.trust.seal(
            Ack(step=self.reported, participant=topics.RECORDER, sent=self.acks_sent,
                vehicles=[t for t, _ in self.flooding],
                deliveries=[min(r, 2**32 - 1) for _, r in self.flooding]), topics.ACK))

    def _on_control(self, data: bytes) -> None:
        try:                 # with the run's keys the checks refused what does not decode
            msg = deserialize_message(data, RunControl)
        except Exception:    # without them, anything may come: not a RunControl
            return
        if msg.state != RunControl.RUNNING and self.final is None:
            self.final, self.final_at = msg, time.monotonic()
            self.get_logger().info(f"run {self.end_name(msg)} at step {msg.last_step}"
                                   + (f": {msg.reason}" if msg.reason else "") + "; draining")

    def _open_channel(self, t: _Topic) -> int:
        """Register the topic's MCAP channel, with the QoS its publishers offer now."""
        infos = self.get_publishers_info_by_topic(t.name)
        profiles = [i.qos_profile for i in infos] or [t.qos]
        t.channel = self.writer.add_topic(t.name, t.type, offered_qos_yaml(profiles))
        return t.channel

    def _is_own(self, info) -> bool:
        return info.node_name == self.get_name() and info.node_namespace == self.get_namespace()

    # -- handshake and end -------------------------------------------------------------------
    def check(self):
        now = time.monotonic()
        count = self.writer.message_count
        if count != self._last_count:
            self._last_count, self._last_change = count, now
        if self.final is None or self.exit_code is not None:
            return
        missing = self._missing_statuses()
        quiet = now - self._last_change >= self.quiet_s
        if quiet and not missing:
            self._finish(ExitStatus.DONE, self.end_name(self.final).lower())
        elif now - self.final_at > self.finish_timeout_s:
            if missing:
                self.get_logger().error(
                    f"closing the recording {self.finish_timeout_s:g} s after the run ended "
                    f"without the last status of: {', '.join(missing)}")
                self._finish(ExitStatus.FAILED, "incomplete")
            else:
                self.get_logger().warning(f"closing the recording {self.finish_timeout_s:g} s "
                                          "after the run ended although messages still arrive")
                self._finish(ExitStatus.DONE, self.end_name(self.final).lower())

    @staticmethod
    def end_name(msg: RunControl) -> str:
        return {RunControl.DONE: "DONE", RunControl.ABORTED: "ABORTED",
                RunControl.STOPPED: "STOPPED"}.get(msg.state, str(msg.state))

    def _missing_statuses(self) -> list[str]:
        if self.final is None or self.final.state not in (RunControl.DONE, RunControl.STOPPED):
            return []
        last = self.final.last_step
        last = min(last, self.scenario.n_steps - 1)
        out = []
        for name in self.status_topics:
            t = self.topics[name]
            step = status_head(t.last).step if t.last else None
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
        self.writer.custom_data["cpf.filed"] = self.bound.as_json()
        self.writer.custom_data["cpf.refused"] = json.dumps(
            {k: n for k, n in self.bound.received().items() if k not in (REPEAT, UNVERIFIED)})
        self.writer.close()
        n = len([c for c in self.writer.counts if c])
        print(f"[recorder] {self.writer.message_count} messages on {n} topics -> "
              f"{self.writer.directory} ({self.writer.custom_data['cpf.end']})",
              file=sys.stderr, flush=True)
        refused = self.floods.refused
        if refused:
            print("[recorder] refused (stored: " + bound_text() + "): " + ", ".join(
                f"{n:,} on {t} (at most {self.floods.peak.get(t, 0):,}/s)"
                for t, n in sorted(refused.items(), key=lambda tn: -tn[1])),
                file=sys.stderr, flush=True)


def make_recorder() -> Process:
    node = RecorderNode()
    gate = ReadinessGate(node, topics.RECORDER, node.needed(), trust=node.checks.trust,
                         sender=BASE, ack_pub=node.ack_pub,
                         ack_readers=lambda: len(node.ack_readers()),
                         started=lambda: node.progress.step >= 0)
    return Process([node], node.exit_status, on_exit=node.close, extra={"gate": gate},
                   gather_s=GATHER_S)


def main(argv=None) -> int:
    return run_process(make_recorder, label="recorder", argv=argv, timeout_sec=0.1,
                       refused=(ConfigError, FileExistsError, MessageTypeError))


if __name__ == "__main__":
    sys.exit(main())
