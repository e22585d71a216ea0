"""`cpf`: the part of ros2cli (ros2 topic / node / bag) cpf's users need, for the PyPI wheels.

One entry point, `cpf` (`cli.py`), with verb classes in ros2cli's style — one small class per
verb with `add_arguments(parser)` and `main(args)` returning an exit status (0 / None) or an
error message (printed to stderr, exit status 1):

    cpf topic list|echo|hz|bw|info     (topic.py)
    cpf node list                      (node.py)
    cpf bag info|play|plot             (bagverbs.py)

The arithmetic (rates, bandwidth, playback timing) is in `rates.py`, free of ROS.

This module holds what every verb that joins the graph shares: `add_graph_arguments`
(`--domain-id`, `--spin-time`) and `GraphNode`, ros2cli's daemon-less DirectNode: a hidden
node (`_cpf_cli_<pid>`, so `cpf node list` leaves it out like `ros2 node list` leaves out
ros2cli's) on one SingleThreadedExecutor that first spins for discovery. rclpy is imported
lazily so that `rates.py` and `--help` need no ROS.
"""
from __future__ import annotations

import os
import sys
import time

from cpf_sim.argtypes import domain_id, non_negative_float

__all__ = ["VerbError", "add_graph_arguments", "GraphNode", "warn", "DEFAULT_SPIN_TIME",
           "QUIET_TIME", "FIND_TIME"]

#: seconds a verb spins for discovery at least (ros2cli's DirectNode: 0.5 s); verbs that look
#: for one topic (echo, hz, bw) stop as soon as it appears
DEFAULT_SPIN_TIME = 1.0
#: after the spin time, verbs that answer with the graph (list, info, node list) keep spinning
#: until it has not changed for QUIET_TIME s, and until something is found, for at most
#: FIND_TIME s in all. Discovery without a daemon is slow on a loaded host: against a live run
#: on 2 busy cores, the 6 nodes of a run appear over 0.1 .. 3 s, up to ~1 s apart (FastDDS
#: re-announces a participant every 3 s, so one missed announcement costs up to 3 s).
QUIET_TIME = 1.5
FIND_TIME = 5.0
HIDDEN_NODE_PREFIX = "_cpf_cli"


class VerbError(RuntimeError):
    """An error a verb reports as one line on stderr, exit status 1 (like ros2cli)."""


def warn(text: str) -> None:
    """A warning on stderr (ros2cli prints its WARNING lines on stdout; cpf keeps stdout
    for the data so that it can be piped)."""
    print(text, file=sys.stderr, flush=True)


def add_graph_arguments(parser) -> None:
    """`--domain-id N` and `--spin-time S`, on every verb that joins the graph."""
    parser.add_argument(
        "--domain-id", type=domain_id, metavar="N", default=None,
        help="ROS_DOMAIN_ID to join (default: the ROS_DOMAIN_ID environment variable, else 0)")
    parser.add_argument(
        "--spin-time", type=non_negative_float, metavar="S", default=DEFAULT_SPIN_TIME,
        help=f"spin time to wait for discovery, in seconds (default: {DEFAULT_SPIN_TIME}); "
             f"verbs that print the graph then wait until it has been unchanged for "
             f"{QUIET_TIME:g} s (at most {FIND_TIME:g} s in all)")


class GraphNode:
    """A hidden rclpy node on its own SingleThreadedExecutor, as a context manager.

    Sets ROS_DOMAIN_ID from `--domain-id` before rclpy.init. `spin_for(seconds, until)`
    spins the executor (never a busy loop) until the time is up or `until()` holds.
    """

    def __init__(self, args, *, parameter_overrides=None):
        self.spin_time = getattr(args, "spin_time", DEFAULT_SPIN_TIME)
        domain = getattr(args, "domain_id", None)
        if domain is not None:
            os.environ["ROS_DOMAIN_ID"] = str(domain)
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        self._rclpy = rclpy
        from rclpy.signals import SignalHandlerOptions

        self.context = rclpy.Context()
        # No rclpy signal handlers: Ctrl-C is Python's KeyboardInterrupt, raised in this thread
        # within one spin (<= 0.1 s), so the verb unwinds through close() and exits with status
        # 2. rclpy's own handler shuts the context down under the verb's feet instead, which
        # raced with its clean-up (a verb could exit 1, or hang in destroy).
        rclpy.init(context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node(f"{HIDDEN_NODE_PREFIX}_{os.getpid()}",
                                      context=self.context,
                                      parameter_overrides=parameter_overrides or [])
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def close(self) -> None:
        try:
            self.executor.shutdown(timeout_sec=0.5)
        except Exception:
            pass
        try:
            self.node.destroy_node()
        except Exception:
            pass
        self._rclpy.try_shutdown(context=self.context)

    def ok(self) -> bool:
        return self.context.ok()

    def spin_once(self, timeout_sec: float = 0.1) -> None:
        self.executor.spin_once(timeout_sec=timeout_sec)

    def spin_for(self, seconds: float | None, until=None, step: float = 0.05) -> bool:
        """Spin for `seconds` (None: forever) or until `until()`; returns whether `until()`
        held (True when there is no `until`)."""
        deadline = None if seconds is None else time.monotonic() + seconds
        while self.ok():
            if until is not None and until():
                return True
            remaining = None if deadline is None else deadline - time.monotonic()
            if remaining is not None and remaining <= 0:
                break
            self.executor.spin_once(timeout_sec=step if remaining is None
                                    else min(step, remaining))
        return until is None or bool(until())

    def sees_others(self) -> bool:
        """Whether any node but this one is in the graph."""
        own = self.node.get_name()
        return any(name != own for name, _ in self.node.get_node_names_and_namespaces())

    def graph_signature(self):
        """Everything the list verbs print: nodes, topics with types and endpoint counts."""
        n = self.node
        topics = sorted((name, tuple(types)) for name, types in n.get_topic_names_and_types())
        return (tuple(sorted(n.get_node_names_and_namespaces())), tuple(topics),
                tuple((name, n.count_publishers(name), n.count_subscribers(name))
                      for name, _ in topics))

    def settle(self, signature=None, ready=None, step: float = 0.05) -> bool:
        """Spin for discovery: at least the spin time; then until `signature()` (default: the
        whole graph) has not changed for QUIET_TIME s and `ready()` (default: some other node
        is seen) holds — for at most max(spin time, FIND_TIME) s in all. Returns `ready()`."""
        signature = signature or self.graph_signature
        ready = ready or self.sees_others
        started = time.monotonic()
        limit = max(self.spin_time, FIND_TIME)
        last, changed = signature(), started
        while self.ok():
            now = time.monotonic()
            elapsed = now - started
            if elapsed >= self.spin_time and (
                    elapsed >= limit or (now - changed >= QUIET_TIME and ready())):
                break
            self.executor.spin_once(timeout_sec=step)
            current = signature()
            if current != last:
                last, changed = current, time.monotonic()
        return bool(ready())

    def discover(self) -> None:
        """ros2cli's DirectNode spin, made robust to slow discovery (see `settle`)."""
        self.settle()

    # -- graph queries ------------------------------------------------------------------
    def topic_types(self, topic: str) -> list[str] | None:
        for name, types in self.node.get_topic_names_and_types():
            if name == topic:
                return list(types)
        return None

    def wait_for_topic(self, topic: str, seconds: float | None, settle: float = 0.2):
        """Spin until `topic` is in the graph (then `settle` s more, so that the rest of its
        endpoints are discovered too) or `seconds` are up; returns its types or None."""
        started = time.monotonic()
        found = self.spin_for(seconds, until=lambda: self.topic_types(topic) is not None)
        if found and settle > 0:
            left = settle if seconds is None else min(settle, seconds -
                                                      (time.monotonic() - started))
            if left > 0:
                self.spin_for(left)
        return self.topic_types(topic)
