"""The clock of an async run (`--clock async`): it starts the run, keeps ROS time, and ends
the run; it never paces a step.

Once every participant is ready (the lockstep readiness handshake) it publishes Step 0, whose
`t` is the ROS time at which every vehicle's step 0 is due; each vehicle then steps on its
own timer. ROS time is the wall clock (`time: wall`), or /clock (`time: sim`), which this node
publishes smoothly at `rate` x real time, TICKS_PER_STEP times per step of ROS time, from 0
when the node starts. Step 0 is due START_LEAD_S of wall time after the start, on a whole
step of ROS time. The run ends at t_final of ROS time after the start, once the
relay has every vehicle's last status (DONE); a vehicle silent for `timeout` s of wall time
aborts it, naming the vehicle. Its lines on stdout are the lockstep clock's
(`clock_lines`): progress is the slowest vehicle's step.
"""
from __future__ import annotations

import math
import time
from pathlib import Path

from cpf_msgs.msg import Ack, RunControl, Scenario, Step
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock

from cpf_coordination.config import ConfigError
from cpf_msgs_py import topics
from cpf_msgs_py.convert import clock_cdr
from cpf_msgs_py.signing import BASE, Trust
from cpf_sim.keys.key_file import read_keys
from cpf_sim.modes import ExitStatus, TimeSource
from cpf_sim.scenario.definition import load_run_scenario

from . import clock_lines
from .async_relay import TICKS_PER_STEP, AsyncRelayNode, steady_clock
from .clock import HEARTBEAT_S, end_status, run_status, say
from .participant import ready_instance

__all__ = ["AsyncClockNode", "TIMES", "START_LEAD_S"]

TIMES = tuple(t.value for t in TimeSource)    # ROS time: the clock's /clock, or the system's
START_LEAD_S = 0.5         # wall time from the start's Step 0 to step 0: every vehicle has it


class AsyncClockNode(Node):
    """Starts an async run, publishes /clock (time: sim) and ends the run."""

    def __init__(self, relay: AsyncRelayNode):
        super().__init__("clock", start_parameter_services=False,
                         parameter_overrides=[Parameter("use_sim_time", value=False)])
        file = self.declare_parameter("scenario_file", "").value
        scenario = load_run_scenario(file, self.declare_parameter("base_dir", "").value)
        self.trust = Trust(read_keys(self.declare_parameter("keys_file", "").value,
                                     scenario.names, base=True), scenario.names)
        self.relay, self.rejected = relay, {}
        self.time = self.declare_parameter("time", "sim").value
        if self.time not in TIMES:
            raise ConfigError(None, "time", self.time, "'sim' or 'wall'")
        self.rate = float(self.declare_parameter("rate", 1.0).value)
        self.timeout = float(self.declare_parameter("timeout", 10.0).value)
        self.startup_timeout = float(self.declare_parameter("startup_timeout", 60.0).value)
        self.vehicles, self.dt, self.t_final = scenario.names, scenario.dt, scenario.t_final
        self.last_step = scenario.n_steps - 1
        self.waiting_for = {*self.vehicles, topics.RELAY}
        if self.declare_parameter("recorder", True).value:
            self.waiting_for.add(topics.RECORDER)
        self.step_readers = len(self.vehicles) + (topics.RECORDER in self.waiting_for)
        self.ready: set[str] = set()
        self.instances: dict[str, int] = {}
        self.start: float | None = None            # ROS time of step 0
        self.tick, self.ticks, self.wall_start = self.dt / TICKS_PER_STEP, 0, 0.0
        self.result: RunControl | None = None
        self.created = self.printed = time.monotonic()

        lockstep, latched = topics.lockstep_qos(), topics.latched_qos()
        self.clock_pub = self.create_publisher(Clock, topics.CLOCK, lockstep)
        self.step_pub = self.create_publisher(Step, topics.STEP, lockstep)
        self.control_pub = self.create_publisher(RunControl, topics.CONTROL, latched)
        self.scenario_pub = self.create_publisher(Scenario, topics.SCENARIO, latched)
        self.create_subscription(Ack, topics.ACK, self.on_ack, lockstep, raw=True)
        self.scenario_pub.publish(self.trust.seal(
            Scenario(yaml=Path(file).read_text(), nonce=list(self.trust.nonce)), topics.SCENARIO))
        self.control_pub.publish(self.trust.seal(
            RunControl(state=RunControl.RUNNING, last_step=self.last_step), topics.CONTROL))
        if self.time == "sim":
            self.create_timer(self.tick / self.rate, self.publish_clock, clock=steady_clock())
        self.create_timer(0.05, self.watchdog, clock=steady_clock())

    def ros_now(self) -> float:
        return self.ticks * self.tick if self.time == "sim" else time.time()

    def publish_clock(self) -> None:
        """/clock at the last tick reached: rate x the wall time since this node started (the
        nodes' own timers, their readiness announcements among them, run on it)."""
        ticks = math.floor((time.monotonic() - self.created) * self.rate / self.tick)
        if ticks <= self.ticks:
            return
        self.ticks = ticks
        self.clock_pub.publish(clock_cdr(self.ticks * self.tick))

    def on_ack(self, data: bytes) -> None:
        msg, sender, reason = self.trust.open_any(data, Ack, topics.ACK,
                                                  (BASE, *self.trust.keys.vehicles))
        if not reason and sender != (BASE if msg.participant not in self.trust.keys.vehicles
                                     else msg.participant):
            reason = "unknown_sender"
        if reason:
            self.rejected[reason] = self.rejected.get(reason, 0) + 1
        elif msg.step == topics.READY_STEP and msg.participant in self.waiting_for:
            first = self.instances.setdefault(msg.participant, ready_instance(msg.sent))
            if first != ready_instance(msg.sent) and self.result is None:
                self.finish(RunControl.ABORTED, f"two processes announce themselves as "
                            f"{msg.participant}: each participant must run once")
            self.ready.add(msg.participant)

    def maybe_start(self) -> None:
        if (self.start is not None or self.result is not None or self.ready < self.waiting_for
                or self.step_pub.get_subscription_count() < self.step_readers):
            return
        self.wall_start = time.monotonic()
        lead = START_LEAD_S * (self.rate if self.time == "sim" else 1.0)
        self.start = math.ceil((self.ros_now() + lead) / self.dt) * self.dt
        self.step_pub.publish(self.trust.seal(Step(
            step=0, t=self.start, vehicles=self.vehicles, inbox_counts=[0] * len(self.vehicles)),
            topics.STEP))
        say(clock_lines.Progress(0, 0.0, 0, None))

    def watchdog(self) -> None:
        if self.result is not None:
            return
        self.maybe_start()
        now = time.monotonic()
        if self.start is None:
            if now - self.created > self.startup_timeout:
                self.finish(RunControl.ABORTED, f"not ready after {self.startup_timeout:g} s: "
                            + ", ".join(sorted(self.waiting_for - self.ready)))
            return
        last = self.relay.last_status
        if all(k == self.last_step for k in last.values()) \
                and self.ros_now() >= self.start + self.t_final - 1e-9:
            self.relay.publish_stats(force=True)
            return self.finish(RunControl.DONE, f"completed {self.last_step + 1} steps")
        silent = sorted(v for v, k in last.items() if k < self.last_step
                        and now - self.relay.heard.get(v, self.wall_start) > self.timeout)
        if silent:
            return self.finish(RunControl.ABORTED, "no status from " + ", ".join(
                f"{v} (last step {last[v]})" for v in silent)
                + f" within {self.timeout:g} s: the vehicle died, hangs or cannot keep up")
        if now - self.printed >= HEARTBEAT_S / 2:
            self.printed = now
            say(clock_lines.Progress(max(min(last.values()), 0), now - self.wall_start,
                                     sum(self.relay.sent.values()), None))

    def finish(self, state: int, reason: str) -> None:
        last = min(self.relay.last_status.values())
        self.result = RunControl(state=state, reason=reason,
                                 last_step=self.last_step if state == RunControl.DONE else last)
        self.control_pub.publish(self.trust.seal(self.result, topics.CONTROL))
        say(clock_lines.Progress(max(last, 0), time.monotonic() - self.wall_start,
                                 sum(self.relay.sent.values()), None))
        say(clock_lines.End(run_status(self.result)))
        self.control_pub.wait_for_all_acked(Duration(seconds=2.0))

    def exit_status(self) -> ExitStatus | None:
        return end_status(self.result, self.rejected)
