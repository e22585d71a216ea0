"""The clock (simulation) node: owns sim time and the lockstep barrier; ends the run.

Protocol (all topics RELIABLE + KEEP_ALL, so no step is lost, merged or reordered):
 1. every participant (the vehicles, the relay, the recorder) announces Ack{-1} when its
    publishers and subscriptions are matched; once all have, and the Step writer has matched
    every reader, the clock publishes /clock = 0 and Step 0;
 2. vehicles compute step k (after their Delivery for k is in), publish their packets of k
    and then VehicleStatus k, which acknowledges step k and announces how many packets;
 3. the relay, holding every status k and the packets announced, publishes the Deliveries
    for k+1 and Ack{k, sent, deliveries per vehicle};
 4. on the relay's Ack k the clock publishes /clock = t_(k+1) and Step{k+1, inbox counts}.
The clock advances only on acks (never on timers), so lockstep mode is deterministic and as
fast as the slowest participant; real-time mode additionally holds each step until wall time
reaches t / rate. After the last step, or when no ack came within `timeout` seconds, the
clock publishes RunControl DONE or ABORTED (latched) and exits; every other node stops on it.
The abort names the culprit: the vehicles the relay reported waiting for (RelayStats
.waiting_for), else the relay.

    python -m cpf_sim.clock_node --ros-args -p scenario_file:=run/scenario.yaml \
        [-p mode:=lockstep|realtime] [-p rate:=1.0] [-p timeout:=10.0] [-p recorder:=true]
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

from rclpy.duration import Duration
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String

from cpf_coordination.config import ConfigError
from cpf_msgs.msg import Ack, RelayStats, RunControl, Step
from cpf_msgs_py import topics
from cpf_msgs_py.convert import time_msg
from cpf_msgs_py.lean_node import LeanNode, run_node
from cpf_vehicle.node import load_run_scenario


class ClockNode(LeanNode):
    def __init__(self):
        super().__init__("clock")
        self.declare_parameter("scenario_file", "")
        self.declare_parameter("base_dir", "")
        self.declare_parameter("mode", "lockstep")
        self.declare_parameter("rate", 1.0)
        self.declare_parameter("timeout", 10.0)
        self.declare_parameter("startup_timeout", 60.0)
        self.declare_parameter("recorder", True)
        self.declare_parameter("participants", [""])   # override (bare-barrier benchmark)
        scenario = load_run_scenario(self)
        self.mode = self.get_parameter("mode").value
        if self.mode not in ("lockstep", "realtime"):
            raise ConfigError(None, "mode", self.mode, "'lockstep' or 'realtime'")
        self.rate = float(self.get_parameter("rate").value)
        if not self.rate > 0:
            raise ConfigError(None, "rate", self.rate, "a real-time factor > 0")
        self.timeout = float(self.get_parameter("timeout").value)
        self.startup_timeout = float(self.get_parameter("startup_timeout").value)
        self.dt, self.last_step = scenario.dt, scenario.n_steps - 1
        override = [p for p in self.get_parameter("participants").value if p]
        self.vehicles = override or scenario.names
        # who acks steps: the relay (for the vehicles), or each barrier participant
        self.stepping = override or [topics.RELAY]
        self.relay_waiting: tuple[int, list[str]] = (-1, [])   # last RelayStats waiting report
        self.waiting_for = set(self.vehicles) | set(self.stepping)
        if self.get_parameter("recorder").value:
            self.waiting_for.add(topics.RECORDER)
        self.ready: set[str] = set()
        # Step readers: the vehicles (or barrier participants) and the recorder; not the relay
        self.step_readers = len(self.vehicles) + (topics.RECORDER in self.waiting_for)
        self.acks: dict[int, dict[str, Ack]] = {}
        self.step = -1
        self.sent_total = 0
        self.result: RunControl | None = None
        self.started = self.last_progress = time.monotonic()
        self.wall_start = 0.0

        lockstep, latched = topics.lockstep_qos(), topics.latched_qos()
        self.clock_pub = self.create_publisher(Clock, topics.CLOCK, lockstep)
        self.step_pub = self.create_publisher(Step, topics.STEP, lockstep)
        self.control_pub = self.create_publisher(RunControl, topics.CONTROL, latched)
        self.scenario_pub = self.create_publisher(String, topics.SCENARIO, latched)
        self.create_subscription(Ack, topics.ACK, self.on_ack, lockstep)
        self.create_subscription(RelayStats, topics.RELAY_STATS, self.on_relay_stats, lockstep)
        text = Path(self.get_parameter("scenario_file").value).read_text()
        self.scenario_pub.publish(String(data=text))
        self.control_pub.publish(RunControl(state=RunControl.RUNNING, last_step=self.last_step))
        self.create_timer(0.25, self.watchdog)

    # -- the barrier -------------------------------------------------------------------------
    def on_ack(self, msg: Ack):
        if msg.step == topics.READY_STEP:
            if msg.participant in self.waiting_for:
                self.ready.add(msg.participant)
                self.maybe_start()
            return
        if msg.step < self.step or msg.participant not in self.stepping:
            return
        self.acks.setdefault(msg.step, {})[msg.participant] = msg
        acks = self.acks.get(self.step, {})
        if len(acks) == len(self.stepping):
            del self.acks[self.step]
            self.sent_total += sum(a.sent for a in acks.values())
            if self.step == self.last_step:
                self.finish(RunControl.DONE, f"completed {self.last_step + 1} steps")
                return
            relay = acks.get(topics.RELAY)
            if relay is not None:
                counts = dict(zip(relay.vehicles, relay.deliveries))
                inbox = [counts.get(v, 0) for v in self.vehicles]
            else:
                inbox = [0] * len(self.vehicles)
            self.publish_step(self.step + 1, inbox)

    def maybe_start(self):
        # a reader being matched on its side does not mean this writer matched it yet: a Step
        # published before that would be lost to it, so wait for both sides
        if (self.step < 0 and self.result is None and self.ready >= self.waiting_for
                and self.step_pub.get_subscription_count() >= self.step_readers):
            self.wall_start = time.monotonic()
            self.publish_step(0, [0] * len(self.vehicles))

    def publish_step(self, k: int, inbox: list[int]):
        t = k * self.dt
        if self.mode == "realtime":
            delay = self.wall_start + t / self.rate - time.monotonic()
            if delay > 0:
                time.sleep(delay)   # nothing else is due on this node while it paces
        self.step = k
        self.last_progress = time.monotonic()
        self.clock_pub.publish(Clock(clock=time_msg(t)))
        self.step_pub.publish(Step(step=k, t=t, vehicles=self.vehicles, inbox_counts=inbox))
        self.report_progress(k)

    def report_progress(self, k: int, every: float = 0.5):
        now = time.monotonic()
        if k == 0 or k == self.last_step or now - getattr(self, "_printed", 0.0) >= every:
            self._printed = now
            print(f"progress {k} {now - self.wall_start:.6f} {self.sent_total}", flush=True)

    # -- ending ------------------------------------------------------------------------------
    def watchdog(self):
        if self.result is not None:
            return
        now = time.monotonic()
        self.maybe_start()
        if self.step < 0 and now - self.started > self.startup_timeout:
            missing = sorted(self.waiting_for - self.ready) or [
                f"{topics.STEP} matched {self.step_pub.get_subscription_count()} of "
                f"{self.step_readers} readers"]
            self.finish(RunControl.ABORTED, f"not ready after {self.startup_timeout:g} s: "
                        + ", ".join(missing))
        elif self.step >= 0 and now - self.last_progress > self.timeout:
            acked = set(self.acks.get(self.step, {}))
            step, waiting = self.relay_waiting
            # the relay acks for the vehicles: name those it waits for, else the relay itself
            missing = (sorted(waiting) if step == self.step and waiting
                       else sorted(set(self.stepping) - acked))
            self.finish(RunControl.ABORTED,
                        f"no ack for step {self.step} (t = {self.step * self.dt:g} s) from "
                        f"{', '.join(missing)} within {self.timeout:g} s: the participant "
                        "died or hangs")

    def on_relay_stats(self, msg: RelayStats):
        self.relay_waiting = (msg.step + 1, list(msg.waiting_for))

    def finish(self, state: int, reason: str):
        self.result = RunControl(state=state, last_step=self.step, reason=reason)
        self.control_pub.publish(self.result)
        self.control_pub.wait_for_all_acked(Duration(seconds=2.0))

    def exit_status(self) -> int | None:
        """0 when the run completed, 3 when it was aborted (the reason on stderr)."""
        if self.result is None:
            return None
        if self.result.state == RunControl.ABORTED:
            print(f"[clock] run aborted: {self.result.reason}", file=sys.stderr, flush=True)
            return 3
        return 0


def main(argv=None) -> int:
    return run_node(ClockNode, label="clock", argv=argv, refused=(ConfigError,))


if __name__ == "__main__":
    sys.exit(main())
