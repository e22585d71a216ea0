"""The clock (simulation) node: owns sim time and the lockstep barrier, and ends the run.

Step k+1 goes out only once every ack of step k is in (never on a timer), so lockstep mode is
deterministic; real-time mode also paces steps to wall time. The protocol, and how an abort
names its culprit: docs/architecture.md, "The lockstep protocol".

    python -m cpf_sim.ros.clock --ros-args -p scenario_file:=run/scenario.yaml \
        [-p clock:=lockstep|realtime] [-p rate:=1.0] [-p timeout:=10.0] [-p recorder:=true]

What it prints on stdout, for the launcher: `cpf_sim.ros.clock_lines`.
"""
from __future__ import annotations

import math
import sys
import time
from pathlib import Path

from cpf_msgs.msg import Ack, RelayStats, RunControl, Scenario, Step
from rclpy.duration import Duration
from rclpy.node import Node
from rosgraph_msgs.msg import Clock

from cpf_coordination.config import ConfigError
from cpf_msgs_py import topics
from cpf_msgs_py.convert import clock_cdr
from cpf_msgs_py.signing import BASE, Trust
from cpf_sim.keys.key_file import read_keys
from cpf_sim.modes import ClockMode, ExitStatus
from cpf_sim.scenario.definition import load_run_scenario

from . import clock_lines
from .participant import ready_instance
from .runtime import Process, run_process

# steps the run may go ahead of what the recorder holds (bounds the writers' backlog)
RECORDER_WINDOW = 200
HEARTBEAT_S = 1.0     # at most this long without a line on stdout while the loop runs


class ClockNode(Node):
    """Sim time and the lockstep barrier: Step k+1 only once every ack of step k is in."""

    def __init__(self):
        super().__init__("clock", start_parameter_services=False)
        file = self.declare_parameter("scenario_file", "").value
        scenario = load_run_scenario(file, self.declare_parameter("base_dir", "").value)
        self.trust = Trust(read_keys(self.declare_parameter("keys_file", "").value,
                                     scenario.names, base=True), scenario.names)
        self.rejected: dict[str, int] = {}         # control messages refused, by reason
        self.read_pacing()
        self.dt, self.last_step = scenario.dt, scenario.n_steps - 1
        # participants override: the bare-barrier benchmark steps do-nothing participants
        override = [p for p in self.declare_parameter("participants", [""]).value if p]
        self.vehicles = override or scenario.names
        self.stepping = override or [topics.RELAY]     # who acks steps
        self.waiting_for = set(self.vehicles) | set(self.stepping)
        if self.declare_parameter("recorder", True).value:
            self.waiting_for.add(topics.RECORDER)
        # Step readers: one per vehicle process (a process of several vehicles reads Step
        # once, `StepSubscription`; 0: one per vehicle or barrier participant) and the
        # recorder; not the relay
        processes = self.declare_parameter("vehicle_processes", 0).value or len(self.vehicles)
        self.step_readers = processes + (topics.RECORDER in self.waiting_for)
        self.relay_stats: bytes | None = None      # the last RelayStats (decoded if needed)
        self.ready: set[str] = set()
        self.instances: dict[str, int] = {}       # participant: its ready announcer's instance
        self.acks: dict[int, dict[str, Ack]] = {}
        self.step, self.sent_total = -1, 0
        self.diverged: Ack | None = None           # the relay's first Ack that says so
        self.recording = topics.RECORDER in self.waiting_for
        self.recorded = -1                         # the last step the recording holds
        self.flood: list[tuple[str, int]] = []     # the recorder's: (topic, refused/s)
        self.flood_at = 0.0
        self.closed: tuple[int, list[int]] | None = None   # a closed step, not yet followed
        self.closed_at = 0.0
        self.result: RunControl | None = None
        self.started = self.last_progress = self.printed = time.monotonic()
        self.wall_start = 0.0

        lockstep, latched = topics.lockstep_qos(), topics.latched_qos()
        self.clock_pub = self.create_publisher(Clock, topics.CLOCK, lockstep)
        self.step_pub = self.create_publisher(Step, topics.STEP, lockstep)
        self.control_pub = self.create_publisher(RunControl, topics.CONTROL, latched)
        self.scenario_pub = self.create_publisher(Scenario, topics.SCENARIO, latched)
        self.create_subscription(Ack, topics.ACK, self.on_ack, lockstep, raw=True)
        self.create_subscription(RelayStats, topics.RELAY_STATS, self.on_relay_stats, lockstep,
                                 raw=True)
        self.scenario_pub.publish(self.trust.seal(
            Scenario(yaml=Path(file).read_text(), nonce=list(self.trust.nonce)), topics.SCENARIO))
        self.control_pub.publish(self.trust.seal(
            RunControl(state=RunControl.RUNNING, last_step=self.last_step), topics.CONTROL))
        self.create_timer(0.25, self.watchdog)

    def read_pacing(self) -> None:
        """clock (lockstep | realtime), rate, and the step and start-up timeouts."""
        clock = self.declare_parameter("clock", ClockMode.LOCKSTEP.value).value
        if clock not in [m.value for m in ClockMode]:
            raise ConfigError(None, "clock", clock, "'lockstep' or 'realtime'")
        self.clock_mode = ClockMode(clock)
        self.rate = float(self.declare_parameter("rate", 1.0).value)
        if not self.rate > 0:
            raise ConfigError(None, "rate", self.rate, "a real-time factor > 0")
        self.timeout = float(self.declare_parameter("timeout", 10.0).value)
        self.stop_on_divergence = bool(self.declare_parameter("stop_on_divergence", False).value)
        self.startup_timeout = float(self.declare_parameter("startup_timeout", 60.0).value)

    # -- the barrier -------------------------------------------------------------------------
    def on_ack(self, data: bytes):
        # the relay's and the recorder's carry the base's tag, a vehicle's its own
        msg, sender, reason = self.trust.open_any(data, Ack, topics.ACK,
                                                  (BASE, *self.trust.keys.vehicles))
        if not reason and sender != (BASE if msg.participant not in self.trust.keys.vehicles
                                     else msg.participant):
            reason = "unknown_sender"               # a vehicle's tag on another's Ack
        if not reason and msg.step == topics.READY_STEP \
                and msg.participant in self.waiting_for and self.announced_twice(msg):
            return
        if not reason and msg.step == topics.READY_STEP and self.step >= 0 \
                and msg.participant in self.waiting_for:
            return                  # a participant's ready announcement, repeated: not news
        if reason or not self.valid_ack(msg):
            self.refuse(reason or "invalid_ack")
            return
        if msg.step == topics.READY_STEP:
            self.ready.add(msg.participant)
            self.maybe_start()
        elif msg.participant == topics.RECORDER:
            self.recorded = msg.step
            self.flood = list(zip(msg.vehicles, msg.deliveries, strict=False))
            self.flood_at = time.monotonic()
            self.advance()
        else:
            self.on_step_ack(msg)

    def announced_twice(self, msg: Ack) -> bool:
        """True when another process announced itself under this participant's name before
        (two hosts started the same vehicle): the run is aborted, naming it."""
        instance = ready_instance(msg.sent)
        first = self.instances.setdefault(msg.participant, instance)
        if first == instance:
            return False
        if self.result is None:
            self.finish(RunControl.ABORTED, f"two processes announce themselves as "
                        f"{msg.participant} (instances {first:#06x} and {instance:#06x}): "
                        "each participant must run once (is it started on two hosts?)")
        return True

    def on_step_ack(self, msg: Ack) -> None:
        self.acks.setdefault(msg.step, {})[msg.participant] = msg
        acks = self.acks.get(self.step, {})
        if len(acks) < len(self.stepping):
            return
        del self.acks[self.step]
        self.sent_total += sum(a.sent for a in acks.values())
        relay = acks.get(topics.RELAY)
        if relay is not None and not math.isnan(relay.diverged_at):
            self.diverged = relay
        if relay is not None:
            counts = dict(zip(relay.vehicles, relay.deliveries, strict=True))
            inbox = [counts.get(v, 0) for v in self.vehicles]
        else:
            inbox = [0] * len(self.vehicles)
        self.closed, self.closed_at = (self.step, inbox), time.monotonic()
        self.advance()

    def ending(self) -> tuple[int, str] | None:
        """(state, reason) when the step just closed ends the run, else None."""
        if self.step == self.last_step:
            return RunControl.DONE, f"completed {self.last_step + 1} steps"
        if self.diverged is not None and self.stop_on_divergence:
            return RunControl.STOPPED, (f"diverged at t = {self.diverged.diverged_at:g} s "
                                        f"({self.diverged.divergence_cause})")
        return None

    def advance(self) -> None:
        """Once the step is closed: end the run or start the next step, as soon as the
        recorder is within RECORDER_WINDOW steps (and, to end the run, holds its last step),
        so a slow or paused recorder slows the run rather than losing its end."""
        if self.closed is None or self.result is not None:
            return
        k, inbox = self.closed
        end = self.ending()
        if self.recording and self.recorded < (k if end else k + 1 - RECORDER_WINDOW):
            return                                   # wait for the recorder
        self.closed = None
        if end is not None:
            self.report_progress(k, force=True)
            self.finish(*end)
        else:
            self.publish_step(k + 1, inbox)

    def maybe_start(self):
        # a reader being matched on its side does not mean this writer matched it yet: a Step
        # published before that would be lost to it, so wait for both sides
        if (self.step < 0 and self.result is None and self.ready >= self.waiting_for
                and self.step_pub.get_subscription_count() >= self.step_readers):
            self.wall_start = time.monotonic()
            self.publish_step(0, [0] * len(self.vehicles))

    def publish_step(self, k: int, inbox: list[int]):
        t = k * self.dt
        if self.clock_mode is ClockMode.REALTIME:
            delay = self.wall_start + t / self.rate - time.monotonic()
            if delay > 0:
                time.sleep(delay)   # nothing else is due on this node while it paces
        self.step = k
        self.last_progress = time.monotonic()
        self.clock_pub.publish(clock_cdr(t))
        self.step_pub.publish(self.trust.seal(Step(step=k, t=t, vehicles=self.vehicles,
                                                   inbox_counts=inbox), topics.STEP))
        self.report_progress(k)

    def report_progress(self, k: int, every: float = 0.5, force: bool = False):
        """A progress line on stdout, for the launcher (at most every `every` s)."""
        now = time.monotonic()
        if force or k == 0 or now - self.printed >= every:
            self.printed = now
            at = self.diverged.diverged_at if self.diverged is not None else None
            say(clock_lines.Progress(k, now - self.wall_start, self.sent_total, at))

    # -- ending ------------------------------------------------------------------------------
    def watchdog(self):
        if self.result is not None:
            return
        now = time.monotonic()
        if now - self.printed >= HEARTBEAT_S:
            self.printed = now                  # the launcher knows this loop still runs
            say(clock_lines.Alive())
        self.maybe_start()
        if self.step < 0 and now - self.started > self.startup_timeout:
            missing = sorted(self.waiting_for - self.ready) or [
                f"{topics.STEP} matched {self.step_pub.get_subscription_count()} of "
                f"{self.step_readers} readers"]
            self.finish(RunControl.ABORTED, f"not ready after {self.startup_timeout:g} s: "
                        + ", ".join(missing))
        elif self.closed is not None and now - self.closed_at > self.timeout:
            self.finish(RunControl.ABORTED, self.stalled(
                f"the recorder has recorded up to step {self.recorded} and has not kept up "
                f"within {self.timeout:g} s (step {self.step} is waiting for it)",
                "it died, is paused or is too slow"))
        elif self.closed is None and self.step >= 0 and \
                now - self.last_progress > self.timeout:
            acked = set(self.acks.get(self.step, {}))
            step, waiting = self.relay_waiting()
            # the relay acks for the vehicles: name those it waits for, else the relay itself
            missing = (sorted(waiting) if step == self.step and waiting
                       else sorted(set(self.stepping) - acked))
            self.finish(RunControl.ABORTED, self.stalled(
                f"no ack for step {self.step} (t = {self.step * self.dt:g} s) from "
                f"{', '.join(missing)} within {self.timeout:g} s",
                "the participant died or hangs"))

    def stalled(self, what: str, why: str) -> str:
        """Why the run aborts: `what` did not come, and the flood the recorder reported while
        the run made no progress (a topic on which refused messages pour in; the report may
        wait behind them if that topic is /cpf/ack), else the usual `why`."""
        if not self.flood or time.monotonic() - self.flood_at > self.timeout:
            return f"{what}: {why}"
        floods = ", ".join(f"{rate:,} refused messages/s arrive on {topic}"
                           for topic, rate in self.flood)
        return f"no progress for {self.timeout:g} s while {floods}: {what}"

    def valid_ack(self, msg: Ack) -> bool:
        """A ready Ack from an expected participant, or the first Ack of the current step from
        one that steps (the relay's with an inbox count per vehicle)."""
        if msg.step == topics.READY_STEP:
            return msg.participant in self.waiting_for and self.step < 0
        if msg.participant == topics.RECORDER:      # the same step again: a flood report
            return self.recording and self.recorded <= msg.step <= self.last_step
        if msg.participant not in self.stepping or msg.step != self.step \
                or self.result is not None:
            return False
        if msg.participant in self.acks.get(msg.step, {}) or (
                self.closed is not None and self.closed[0] == msg.step):
            return False                             # a replay
        return msg.participant != topics.RELAY or (
            list(msg.vehicles) == list(self.vehicles)
            and len(msg.deliveries) == len(self.vehicles))

    def on_relay_stats(self, data: bytes):
        # kept as bytes: only an abort reads it, and decoding one per step costs the run
        if self.trust.check(data, RelayStats, topics.RELAY_STATS):
            self.relay_stats = data
        else:
            self.refuse("bad_mac")

    def refuse(self, reason: str) -> None:
        self.rejected[reason] = self.rejected.get(reason, 0) + 1

    def relay_waiting(self) -> tuple[int, list[str]]:
        """(the step the relay waits to close, the vehicles it waits for), from its last
        RelayStats."""
        msg = self.trust.open(self.relay_stats, RelayStats, topics.RELAY_STATS)[0] \
            if self.relay_stats else None
        return (msg.step + 1, list(msg.waiting_for)) if msg is not None else (-1, [])

    def finish(self, state: int, reason: str):
        self.result = RunControl(state=state, last_step=self.step, reason=reason)
        self.control_pub.publish(self.trust.seal(self.result, topics.CONTROL))
        say(clock_lines.End(run_status(self.result)))   # the launcher: the run has ended, so
        self.control_pub.wait_for_all_acked(Duration(seconds=2.0))   # the process ends soon

    def exit_status(self) -> ExitStatus | None:
        """DONE when the run completed, ABORTED when it was aborted (the reason on stderr)."""
        return end_status(self.result, self.rejected,
                          "not the base's or a vehicle's for this run, or not valid for it: ")


def run_status(result: RunControl) -> ExitStatus:
    """The exit status for a run's result: ABORTED when the run was aborted, else DONE (also
    when it stopped at a divergence: the launcher's command says DIVERGED)."""
    return ExitStatus.ABORTED if result.state == RunControl.ABORTED else ExitStatus.DONE


def end_status(result: RunControl | None, rejected: dict[str, int],
               refused: str = "") -> ExitStatus | None:
    """A clock's exit status (lockstep or async): None while the run goes on, then
    `run_status`, with the control messages it refused by reason (`refused`: what they were)
    and an abort's reason on stderr."""
    if result is None:
        return None
    if rejected:
        reasons = ", ".join(f"{r} {n}" for r, n in sorted(rejected.items()))
        print(f"[clock] refused {sum(rejected.values())} control messages ({refused}"
              f"{reasons})", file=sys.stderr, flush=True)
    if result.state == RunControl.ABORTED:
        print(f"[clock] run aborted: {result.reason}", file=sys.stderr, flush=True)
    return run_status(result)


def say(line: clock_lines.Line) -> None:
    """One line of the clock's protocol on stdout, flushed at once (the launcher follows)."""
    print(clock_lines.format(line), flush=True)


def make_clock() -> Process:
    node = ClockNode()
    return Process([node], node.exit_status)


def main(argv=None) -> int:
    return run_process(make_clock, label="clock", argv=argv, refused=(ConfigError,))


if __name__ == "__main__":
    sys.exit(main())
