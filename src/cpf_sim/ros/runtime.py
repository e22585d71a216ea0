"""The node runtime of a lockstep run: the loop that spins its nodes, and the one `main`.

Every node process of a run (vehicle, relay, clock, recorder) is `run_process(make, ...)`:
rclpy.init, `make()` builds the process's nodes, `LeanLoop` spins them until the process says
it is done, `drain` waits until reliable readers hold everything published, and the exit
status says how it ended. Why a loop of our own: docs/architecture.md, "The node runtime".
`kill -USR1 PID` writes every thread's stack to the process's stderr (its log) and goes on:
the launcher does so to a node that does not stop, before it kills it. SIGINT or SIGTERM, at
any stage, ends it with one line naming the signal and the stage, and exit status 130.
"""
from __future__ import annotations

import faulthandler
import signal
import sys
import time
from dataclasses import dataclass, field
from typing import Callable

import rclpy
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from cpf_sim.entry import INTERRUPTS, raise_on_interrupt
from cpf_sim.modes import ExitStatus

from . import rclpy_internals as internals

__all__ = ["Process", "LeanLoop", "run_process", "drain", "StopSignals", "Stopped"]


@dataclass
class Process:
    """What one node process runs: its nodes, when it is done, and what to do at exit."""

    nodes: list[Node]
    exit_status: Callable[[], int | None]      # None while there is work; then the status
    on_exit: Callable[[], None] | None = None  # runs in every case, before the nodes go
    extra: dict = field(default_factory=dict)  # what tests and benchmarks may inspect
    gather_s: float = 0.0                      # LeanLoop's: at most one wake-up this often


class LeanLoop:
    """Runs the subscription and timer callbacks of some nodes, in place of an Executor.

    One rcl wait set is kept while the nodes' entities stay the same, and a ready subscription
    is drained (every queued message, in order) before the next wait; so is, unasked, one on
    a topic the nodes also write, which may hold what an earlier callback of this wake-up
    published (one wake-up less per step in the base). Callbacks run in this
    thread, one at a time, like a SingleThreadedExecutor with one callback group.

    `gather_s`: a process off the lockstep's critical path (the recorder) waits at most once
    every `gather_s` seconds and takes all that came meanwhile, instead of waking for every
    message of a step: a wake-up costs more than taking a message (docs/design.md, D38).
    """

    def __init__(self, nodes: list[Node], gather_s: float = 0.0):
        self.nodes = list(nodes)
        self.context = self.nodes[0].context
        self._key, self._timers = None, []
        self.gather_s, self._woke = gather_s, 0.0

    def _prepare(self):
        # rebuilt only when an entity was made, destroyed or cancelled; otherwise a wake-up
        # re-adds the kept handles alone (a base or recorder of 32 vehicles holds 70-170
        # subscriptions and wakes many times a step: rebuilding the lists cost it half its
        # CPU)
        key = internals.entity_key(self.nodes)
        if key != self._key or any(t.is_canceled() for t in self._timers):
            self._rebuild(key)
        ws = self._wait_set
        ws.clear_entities()
        for h in self._sub_handles:
            ws.add_subscription(h)
        for h in self._timer_handles:
            ws.add_timer(h)
        return ws

    def _rebuild(self, key) -> None:
        subs = [s for n in self.nodes for s in n.subscriptions]
        self._timers = [t for n in self.nodes for t in n.timers if not t.is_canceled()]
        self._wait_set = internals.new_wait_set(self.context, len(subs), len(self._timers))
        self._key = key
        self._sub_handles = [s.handle for s in subs]
        self._timer_handles = [t.handle for t in self._timers]
        # a topic these nodes also write (the relay's Ack to the clock in the base): what a
        # callback published on it is taken in the same wake-up, by a later subscription
        written = {p.topic_name for n in self.nodes for p in n.publishers}
        self._subs = [(s, h.pointer, internals.takes_message_only(s), s.topic_name in written)
                      for s, h in zip(subs, self._sub_handles, strict=True)]

    def _gather(self) -> None:
        """Let `gather_s` pass since the last wake-up before waiting again."""
        rest = self._woke + self.gather_s - time.monotonic()
        if rest > 0:
            time.sleep(rest)

    def spin_once(self, timeout_sec: float) -> None:
        if not self.context.ok():
            raise ExternalShutdownException()
        self._gather()
        ws = self._prepare()
        ws.wait(int(timeout_sec * 1e9))
        self._woke = time.monotonic()
        if not self.context.ok():
            raise ExternalShutdownException()
        ready_timers = ws.get_ready_entities("timer")
        ready_subs = set(ws.get_ready_entities("subscription"))
        for t, h in zip(self._timers, self._timer_handles, strict=True):
            if h.pointer in ready_timers and internals.fire_if_ready(t):
                t.callback()
        for s, pointer, message_only, written_here in self._subs:
            if written_here or pointer in ready_subs:
                self._drain(s, message_only)

    @staticmethod
    def _drain(s, message_only: bool) -> None:
        while (taken := internals.take(s)) is not None:
            if message_only:
                s.callback(taken[0])
            else:
                s.callback(*taken)


DRAIN_S = 10.0      # how long a node waits at its end for reliable readers to take its messages
TEARDOWN_S = 10.0   # how long destroying the nodes and the context may take


def drain(nodes: list[Node], seconds: float = DRAIN_S) -> bool:
    """Wait until every reliable reader acknowledged what the nodes published, at most
    `seconds`; False when a reader did not acknowledge in time.

    A process that exits right after its last publish takes unacknowledged reliable samples
    with it (the recorder, the slowest reader, would lose the run's last statuses).
    """
    deadline = time.monotonic() + seconds
    acked = True
    for node in nodes:
        for publisher in list(node.publishers):
            left = max(0.0, deadline - time.monotonic())
            acked = publisher.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9))) and acked
    return acked


class Stopped(BaseException):
    """A stop signal came (not an Exception: no `except Exception` of a node swallows it)."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


class StopSignals:
    """SIGINT and SIGTERM in a node process, in place of rclpy's handlers (which shut the
    context down under the node's feet: a callback then failed to publish, with a traceback).
    The signal is noted and raised as Stopped between steps of the process: after its
    nodes are made (making them blocks on nothing) and between callbacks, so that no
    publish, write or library call is cut in the middle (a signal raised inside numba's
    loading of the compiled kernels left a traceback in the log). A second is ignored.
    The launcher starts a node with both blocked (any that came during its imports is
    pending): they are unblocked once the handlers are in place."""

    def __init__(self):
        self.signum: int | None = None
        for sig in INTERRUPTS:
            signal.signal(sig, self._on_signal)
        signal.pthread_sigmask(signal.SIG_UNBLOCK, INTERRUPTS)

    def _on_signal(self, signum: int, _frame) -> None:
        if self.signum is not None:
            return
        self.signum = signum

    def check(self) -> None:
        if self.signum is not None:
            raise Stopped(self.signum)


def run_process(make: Callable[[], Process], *, label: str, argv=None, refused: tuple = (),
                timeout_sec: float = 0.2) -> int:
    """The `main` of every node process of a run; returns its exit status.

    A configuration error (an exception of `refused`) exits 2 with one line; SIGINT or SIGTERM
    (`StopSignals`) exits 130 with one line naming it and the stage (starting, running,
    ending); otherwise the process's own status. A teardown that hangs exits 1 after
    TEARDOWN_S, its threads' stacks in the log.
    """
    raise_on_interrupt()          # SIGUSR1: its stacks, even when stuck in C (cpf_sim.entry)
    process, stage = None, "starting"
    try:
        stops = StopSignals()
        rclpy.init(args=argv if argv is not None else sys.argv,
                   signal_handler_options=SignalHandlerOptions.NO)
        process = make()
        stops.check()
        loop = LeanLoop(process.nodes, process.gather_s)
        stage = "running"
        while (status := process.exit_status()) is None:
            stops.check()
            loop.spin_once(timeout_sec)
        stage = "ending"
        if not drain(process.nodes, DRAIN_S):
            # the bound is reported: a reader (the recorder) may lack this node's last messages
            print(f"[{label}] a reader did not acknowledge every message within {DRAIN_S:g} s "
                  "of the end", file=sys.stderr, flush=True)
        stops.check()
        return status
    except refused as exc:
        print(f"[{label}] refused: {exc}", file=sys.stderr, flush=True)
        return ExitStatus.REFUSED
    except Stopped as stop:
        print(f"[{label}] stopped by {signal.Signals(stop.signum).name} while {stage}",
              file=sys.stderr, flush=True)
        return ExitStatus.INTERRUPTED
    except (KeyboardInterrupt, ExternalShutdownException):
        return ExitStatus.INTERRUPTED
    finally:
        # the process is ending: a late Ctrl-C, or the launcher stopping the run at that
        # moment, must not break its teardown (the launcher kills it after a grace if it hangs)
        for sig in INTERRUPTS:
            signal.signal(sig, signal.SIG_IGN)
        if process is not None and process.on_exit is not None:
            process.on_exit()
        # a teardown stuck in the middleware must not keep the process (SIGTERM is ignored
        # now): after TEARDOWN_S its stacks go to the log and it exits with status 1
        faulthandler.dump_traceback_later(TEARDOWN_S, exit=True)
        for node in process.nodes if process is not None else []:
            node.destroy_node()
        rclpy.try_shutdown()
        faulthandler.cancel_dump_traceback_later()
