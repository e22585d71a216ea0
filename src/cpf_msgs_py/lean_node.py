"""`LeanNode`: an rclpy Node without the entities a lockstep step would pay for at every wait.

rclpy's executor rebuilds its wait set in Python before every wait, entity by entity. A plain
Node adds six parameter services and, to every publisher and subscription, default QoS-event
handlers (they only log incompatible QoS): with them a vehicle waits on ~25 entities for the 3
it needs. The lockstep nodes take their parameters from the command line only and detect a QoS
mismatch anyway (a writer that never matches its readers keeps the run from starting, and the
clock says which), so they drop both.
"""
from __future__ import annotations

import sys

import rclpy
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.subscription import Subscription


class LeanNode(Node):
    def __init__(self, node_name: str, **kwargs):
        kwargs.setdefault("start_parameter_services", False)
        super().__init__(node_name, **kwargs)

    def create_publisher(self, *args, **kwargs):
        kwargs.setdefault("event_callbacks", PublisherEventCallbacks(use_default_callbacks=False))
        return super().create_publisher(*args, **kwargs)

    def create_subscription(self, *args, **kwargs):
        kwargs.setdefault("event_callbacks",
                          SubscriptionEventCallbacks(use_default_callbacks=False))
        return super().create_subscription(*args, **kwargs)

    def stop_at_run_end(self) -> None:
        """Follow /cpf/control (latched): once the run is DONE or ABORTED, `exit_status()`
        says 0 and `run_node` ends the node."""
        from cpf_msgs.msg import RunControl
        from cpf_msgs_py import topics

        def on_control(msg: RunControl):
            if msg.state in (RunControl.DONE, RunControl.ABORTED):
                self.run_over = True
        self.run_over = False
        self.create_subscription(RunControl, topics.CONTROL, on_control, topics.latched_qos())

    def exit_status(self) -> int | None:
        """None while the node has work; its exit status once it is done."""
        return 0 if getattr(self, "run_over", False) else None


class LeanLoop:
    """Runs one LeanNode's subscription and timer callbacks, in place of SingleThreadedExecutor.

    rclpy's executor spends most of a lockstep step in Python bookkeeping: per wait it re-enters
    every handle, builds a new wait set, and wraps each callback in a Task. Here one rcl wait
    set is kept while the node's entities stay the same, and a ready subscription is drained
    (every queued message, in order) before the next wait. Callbacks run in this thread, one at
    a time, like a SingleThreadedExecutor with one callback group. Uses rclpy's C extension
    (`rclpy_implementation`), the same calls the executor itself makes.
    """

    def __init__(self, node: Node):
        self.node = node
        self._key = None
        self._wait_set = None

    def _prepare(self):
        subs = list(self.node.subscriptions)
        timers = [t for t in self.node.timers if not t.is_canceled()]
        key = tuple(id(e) for e in subs) + (None,) + tuple(id(t) for t in timers)
        if key != self._key:
            from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
            self._wait_set = _rclpy.WaitSet(len(subs), 0, len(timers), 0, 0, 0,
                                            self.node.context.handle)
            self._key, self._subs, self._timers = key, subs, timers
        ws = self._wait_set
        ws.clear_entities()
        for s in subs:
            ws.add_subscription(s.handle)
        for t in timers:
            ws.add_timer(t.handle)
        return ws

    def spin_once(self, timeout_sec: float) -> None:
        context = self.node.context
        if not context.ok():
            raise ExternalShutdownException()
        ws = self._prepare()
        ws.wait(int(timeout_sec * 1e9))
        if not context.ok():
            raise ExternalShutdownException()
        ready_timers = ws.get_ready_entities("timer")
        ready_subs = ws.get_ready_entities("subscription")
        for t in self._timers:
            # is_timer_ready: rcl reports a cancelled timer as ready
            if t.handle.pointer in ready_timers and t.handle.is_timer_ready():
                t.handle.call_timer()
                t.callback()
        for s in self._subs:
            if s.handle.pointer in ready_subs:
                while True:
                    taken = s.handle.take_message(s.msg_type, s.raw)
                    if taken is None:
                        break
                    if s._callback_type is Subscription.CallbackType.MessageOnly:
                        s.callback(taken[0])
                    else:
                        s.callback(*taken)


def run_node(make_node, *, label: str, argv=None, refused: tuple = (), timeout_sec: float = 0.2,
             on_exit=None) -> int:
    """The `main` of a lockstep node; returns its exit status.

    rclpy.init, `make_node()`, then spin until `node.exit_status()` is not None; on that normal
    end wait (bounded) until every reliable reader acknowledged what the node published, so
    that nothing in flight is lost. A configuration error (an exception of `refused`) exits 2
    with its message; Ctrl-C or SIGTERM (rclpy's handlers shut the context down) exits 130.
    `on_exit(node)` runs in every case before the node is destroyed (the recorder finishes its
    file there).
    """
    from cpf_msgs_py.topics import drain

    rclpy.init(args=argv if argv is not None else sys.argv)
    node = None
    try:
        node = make_node()
        loop = LeanLoop(node)
        while (status := node.exit_status()) is None:
            loop.spin_once(timeout_sec)
        drain(node)
        return status
    except refused as exc:
        print(f"[{label}] refused: {exc}", file=sys.stderr, flush=True)
        return 2
    except (KeyboardInterrupt, ExternalShutdownException):
        return 130
    finally:
        if node is not None:
            if on_exit is not None:
                on_exit(node)
            node.destroy_node()
        rclpy.try_shutdown()
