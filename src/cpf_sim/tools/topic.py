"""`cpf topic list|echo|hz|bw|info`: ros2topic's verbs, same flags and output shapes.

Where cpf differs from ros2cli (Jazzy), on purpose:

- WARNING lines go to stderr (ros2cli prints them on stdout), so stdout is only data.
- echo without MSG_TYPE on a topic not (yet) in the graph: ros2cli gives up after its
  discovery spin ("Could not determine the type for the passed topic"); cpf waits for the
  topic for the whole `--timeout` when one is given (else for `--spin-time`), then fails
  the same way, exit status 1.
- `--timeout S` on echo is ros2cli's: one timer started when echo subscribes — echo ends
  S seconds later, exit status 0, whether or not messages came (it is not an idle timeout).
- hz measures in ROS time like ros2cli (the node's clock), and cpf turns `use_sim_time` on
  when — after the discovery spin — `/clock` has a publisher; so under a lockstep or
  replayed run hz reports the rate in simulated time. `--wall-time` measures in wall time.
  (Always setting use_sim_time would read 0 without a /clock and never report.)
- hz and bw subscribe with the QoS echo's `choose_qos` picks (reliable / transient local
  only when every publisher offers it), as newer ros2cli does; Jazzy's use sensor_data.
"""
from __future__ import annotations

import builtins
import time

from cpf_sim.argtypes import positive_float, positive_int, unsigned_int

from . import FIND_TIME, GraphNode, VerbError, add_graph_arguments, warn
from .rates import BandwidthWindow, RateWindow, format_bw, format_hz

DEFAULT_TRUNCATE_LENGTH = 128
CLOCK_TOPIC = "/clock"


# -- argument types -------------------------------------------------------------------------
def compile_filter(expr: str | None):
    """ros2cli's --filter: a Python expression over `m` (the message) and the builtins."""
    if not expr:
        return None
    try:
        code = compile(expr, "<--filter>", "eval")
    except SyntaxError as e:
        raise VerbError(f"invalid --filter expression {expr!r}: {e.msg}") from None
    env = {"__builtins__": builtins}

    def fn(m):
        try:
            return eval(code, env, {"m": m})
        except Exception as e:  # a filter that fails on a message is a user error
            raise VerbError(f"--filter expression {expr!r} failed on a message: "
                            f"{type(e).__name__}: {e}") from None
    return fn


# -- shared graph helpers ---------------------------------------------------------------------
def expand_topic(node, topic: str) -> str:
    from rclpy.expand_topic_name import expand_topic_name
    from rclpy.validate_full_topic_name import validate_full_topic_name

    try:
        name = expand_topic_name(topic, node.get_name(), node.get_namespace())
        validate_full_topic_name(name)
    except Exception as e:
        raise VerbError(f"invalid topic name {topic!r}: {e}") from None
    return name


def single_type(topic: str, types: list[str]) -> str:
    if len(types) > 1:
        raise VerbError(f"Cannot echo topic '{topic}', as it contains more than one type: "
                        f"[{', '.join(types)}]")
    return types[0]


def message_class(type_name: str):
    from cpf_msgs_py.yaml_dump import MessageTypeError, get_message_class

    try:
        return get_message_class(type_name)
    except MessageTypeError as e:
        raise VerbError(str(e)) from None


def choose_qos(node, topic: str, args=None):
    """ros2cli echo's choose_qos: the --qos-* flags if any is given, else the preset
    (--qos-profile, default sensor_data) made RELIABLE / TRANSIENT_LOCAL when every
    publisher offers it, so that it connects to all of them."""
    from rclpy.qos import (QoSDurabilityPolicy, QoSHistoryPolicy, QoSPresetProfiles,
                           QoSReliabilityPolicy)

    preset = getattr(args, "qos_profile", None) or "sensor_data"
    profile = QoSPresetProfiles.get_from_short_key(preset)
    reliability = getattr(args, "qos_reliability", None)
    durability = getattr(args, "qos_durability", None)
    depth = getattr(args, "qos_depth", None)
    history = getattr(args, "qos_history", None)
    if any(v is not None for v in (reliability, durability, depth, history)):
        if history:
            profile.history = QoSHistoryPolicy.get_from_short_key(history)
        if durability:
            profile.durability = QoSDurabilityPolicy.get_from_short_key(durability)
        if reliability:
            profile.reliability = QoSReliabilityPolicy.get_from_short_key(reliability)
        if depth is not None and depth >= 0:
            profile.depth = depth
        elif profile.durability == QoSDurabilityPolicy.TRANSIENT_LOCAL and profile.depth == 0:
            profile.depth = 1
        return profile
    pubs = node.get_publishers_info_by_topic(topic)
    if not pubs:
        return profile
    reliable = sum(p.qos_profile.reliability == QoSReliabilityPolicy.RELIABLE for p in pubs)
    latched = sum(p.qos_profile.durability == QoSDurabilityPolicy.TRANSIENT_LOCAL for p in pubs)
    if reliable == len(pubs):
        profile.reliability = QoSReliabilityPolicy.RELIABLE
    else:
        if reliable:
            warn("Some, but not all, publishers are offering QoSReliabilityPolicy.RELIABLE. "
                 "Falling back to QoSReliabilityPolicy.BEST_EFFORT as it will connect to all "
                 "publishers")
        profile.reliability = QoSReliabilityPolicy.BEST_EFFORT
    if latched == len(pubs):
        profile.durability = QoSDurabilityPolicy.TRANSIENT_LOCAL
    else:
        if latched:
            warn("Some, but not all, publishers are offering QoSDurabilityPolicy."
                 "TRANSIENT_LOCAL. Falling back to QoSDurabilityPolicy.VOLATILE as it will "
                 "connect to all publishers")
        profile.durability = QoSDurabilityPolicy.VOLATILE
    return profile


def add_qos_arguments(parser, default_profile: str = "sensor_data") -> None:
    from rclpy.qos import (QoSDurabilityPolicy, QoSHistoryPolicy, QoSPresetProfiles,
                           QoSReliabilityPolicy)

    parser.add_argument("--qos-profile", choices=QoSPresetProfiles.short_keys(),
                        default=default_profile,
                        help=f"Quality of service preset profile to subscribe with "
                             f"(default: {default_profile})")
    parser.add_argument("--qos-depth", metavar="N", type=int,
                        help="Queue size setting to subscribe with (overrides depth value of "
                             "--qos-profile option)")
    parser.add_argument("--qos-history", choices=QoSHistoryPolicy.short_keys(),
                        help="History of samples setting to subscribe with (overrides history "
                             "value of --qos-profile option)")
    parser.add_argument("--qos-reliability", choices=QoSReliabilityPolicy.short_keys(),
                        help="Quality of service reliability setting to subscribe with "
                             "(overrides reliability value of --qos-profile option, default: "
                             "Compatible profile with running endpoints)")
    parser.add_argument("--qos-durability", choices=QoSDurabilityPolicy.short_keys(),
                        help="Quality of service durability setting to subscribe with "
                             "(overrides durability value of --qos-profile option, default: "
                             "Compatible profile with running endpoints)")


def topic_argument(parser, what: str = "listen to") -> None:
    parser.add_argument("topic_name", help=f"Name of the ROS topic to {what} "
                                           "(e.g. '/chatter')")


def wait_for_type_blocking(g: GraphNode, topic: str) -> str:
    """ros2cli's get_msg_class(blocking=True) (hz, bw): wait for the topic as long as it
    takes, saying so once (after FIND_TIME: discovery of a busy run can take seconds)."""
    types = g.wait_for_topic(topic, max(g.spin_time, FIND_TIME))
    if types is None:
        warn(f"WARNING: topic [{topic}] does not appear to be published yet")
        types = g.wait_for_topic(topic, None)
        if types is None:       # the context was shut down while waiting
            raise KeyboardInterrupt
    return single_type(topic, types)


# -- verbs ------------------------------------------------------------------------------------
class ListVerb:
    """Output a list of available topics."""

    name = "list"

    def add_arguments(self, parser):
        parser.add_argument("-t", "--show-types", action="store_true",
                            help="Additionally show the topic type")
        parser.add_argument("-c", "--count-topics", action="store_true",
                            help="Only display the number of topics discovered")
        parser.add_argument("--include-hidden-topics", action="store_true",
                            help="Consider hidden topics as well")
        parser.add_argument("-v", "--verbose", action="store_true",
                            help="List full details about each topic")
        add_graph_arguments(parser)

    def main(self, args):
        from rclpy.topic_or_service_is_hidden import topic_or_service_is_hidden

        with GraphNode(args) as g:
            g.discover()
            info = []
            for name, types in sorted(g.node.get_topic_names_and_types()):
                if not args.include_hidden_topics and topic_or_service_is_hidden(name):
                    continue
                info.append((name, list(types), g.node.count_publishers(name),
                             g.node.count_subscribers(name)))
        if args.count_topics:
            print(len(info))
        elif args.verbose:
            for is_pub in (True, False):
                print("\n" + ("Published" if is_pub else "Subscribed") + " topics:")
                for name, types, pubs, subs in info:
                    n = pubs if is_pub else subs
                    if n:
                        what = "publisher" if is_pub else "subscriber"
                        print(f" * {name} [{', '.join(types)}] {n} {what}{'s' if n > 1 else ''}")
        else:
            for name, types, _, _ in info:
                print(f"{name} [{', '.join(types)}]" if args.show_types else name)
        return 0


class EchoVerb:
    """Output messages from a topic."""

    name = "echo"

    def add_arguments(self, parser):
        topic_argument(parser)
        parser.add_argument("message_type", nargs="?",
                            help="Type of the ROS message (e.g. 'std_msgs/msg/String')")
        add_qos_arguments(parser)
        parser.add_argument("--csv", action="store_true",
                            help="Output all recursive fields separated by commas (e.g. for "
                                 "plotting)")
        parser.add_argument("--field", type=str, default=None,
                            help="Echo a selected field of a message. Use '.' to select "
                                 "sub-fields (e.g. '--field pose.pose.position')")
        parser.add_argument("--full-length", "-f", action="store_true",
                            help="Output all elements for arrays, bytes, and string with a "
                                 "length > '--truncate-length'")
        parser.add_argument("--truncate-length", "-l", type=unsigned_int,
                            default=DEFAULT_TRUNCATE_LENGTH,
                            help="The length to truncate arrays, bytes, and string to "
                                 f"(default: {DEFAULT_TRUNCATE_LENGTH})")
        parser.add_argument("--no-arr", action="store_true",
                            help="Don't print array fields of messages")
        parser.add_argument("--no-str", action="store_true",
                            help="Don't print string fields of messages")
        parser.add_argument("--flow-style", action="store_true",
                            help="Print collections in the flow style (not with --csv)")
        parser.add_argument("--no-lost-messages", action="store_true",
                            help="Don't report when a message is lost")
        parser.add_argument("--raw", action="store_true",
                            help="Echo the raw binary representation")
        parser.add_argument("--filter", dest="filter_expr", metavar="EXPR",
                            help="Python expression to filter messages that are printed. "
                                 "Expression can use Python builtins as well as m (the message)")
        parser.add_argument("--once", action="store_true",
                            help="Print the first message received and then exit")
        parser.add_argument("--timeout", metavar="S", type=positive_float, default=None,
                            help="Exit S seconds after subscribing (exit status 0); without "
                                 "MSG_TYPE, also how long to wait for the topic to appear")
        parser.add_argument("--include-message-info", "-i", action="store_true",
                            help="Shows the associated message info")
        add_graph_arguments(parser)

    def main(self, args):
        field = None
        if args.field is not None:
            field = [f for f in args.field.split(".") if f]
            if not field:
                raise VerbError(f"Invalid field value '{args.field}'")
        filter_fn = compile_filter(args.filter_expr)
        truncate = None if args.full_length else args.truncate_length
        started = time.monotonic()
        msg_cls = message_class(args.message_type) if args.message_type else None

        with GraphNode(args) as g:
            topic = expand_topic(g.node, args.topic_name)
            if msg_cls is None:
                wait = args.timeout if args.timeout is not None \
                    else max(g.spin_time, FIND_TIME)
            else:
                wait = g.spin_time     # only to see the publishers' QoS
            types = g.wait_for_topic(topic, wait)
            if msg_cls is None:
                if types is None:
                    warn(f"WARNING: topic [{topic}] does not appear to be published yet")
                    raise VerbError(f"Could not determine the type for the passed topic "
                                    f"'{topic}' (not in the graph after {wait:g} s)")
                msg_cls = message_class(single_type(topic, types))
            qos = choose_qos(g.node, topic, args)
            printer = _EchoPrinter(args, field, filter_fn, truncate)

            if args.include_message_info:
                def callback(msg, info):
                    printer(msg, info)
            else:
                def callback(msg):
                    printer(msg)

            self._subscribe(g, msg_cls, topic, callback, qos, args)
            deadline = None
            if args.timeout is not None:
                # ros2cli starts its timer when it subscribes; the topic wait above (only
                # without MSG_TYPE) comes out of the same budget
                spent = time.monotonic() - started if args.message_type is None else 0.0
                deadline = time.monotonic() + max(0.0, args.timeout - spent)
            while g.ok():
                if printer.done or (deadline is not None and time.monotonic() >= deadline):
                    break
                remaining = 0.1 if deadline is None else min(0.1, deadline - time.monotonic())
                g.spin_once(max(0.0, remaining))
        return 0

    @staticmethod
    def _subscribe(g, msg_cls, topic, callback, qos, args):
        from rclpy.event_handler import SubscriptionEventCallbacks, UnsupportedEventTypeError

        events = None
        if not args.no_lost_messages:
            events = SubscriptionEventCallbacks(message_lost=_message_lost)
        try:
            g.node.create_subscription(msg_cls, topic, callback, qos, event_callbacks=events,
                                       raw=args.raw)
        except UnsupportedEventTypeError:
            g.node.create_subscription(msg_cls, topic, callback, qos, raw=args.raw)


def _message_lost(status) -> None:
    print("A message was lost!!!\n\ttotal count change:"
          f"{status.total_count_change}\n\ttotal count: {status.total_count}", end="---\n",
          flush=True)


class _EchoPrinter:
    def __init__(self, args, field, filter_fn, truncate):
        self.args, self.field, self.filter_fn, self.truncate = args, field, filter_fn, truncate
        self.done = False

    def __call__(self, msg, info=None):
        from cpf_msgs_py.yaml_dump import message_to_csv, message_to_yaml

        if self.done:
            return
        sub = msg
        if self.field is not None and not isinstance(msg, bytes):
            for name in self.field:
                try:
                    sub = getattr(sub, name)
                except AttributeError as e:
                    raise VerbError(f"Invalid field '{'.'.join(self.field)}': {e}") from None
        if self.filter_fn is not None and not self.filter_fn(sub):
            return
        if self.args.once:
            self.done = True
        a = self.args
        if a.include_message_info and info is not None:
            import yaml

            info = dict(info)
            if not a.csv:
                print(yaml.dump(info), end="---\n")
        if not hasattr(sub, "get_fields_and_field_types"):      # raw bytes or a field value
            print(_plain(sub), end="\n---\n", flush=True)
            return
        if a.csv:
            line = message_to_csv(sub, truncate_length=self.truncate, no_arr=a.no_arr,
                                  no_str=a.no_str)
            if a.include_message_info and info is not None:
                line = ",".join(str(v) for v in info.values()) + "," + line
            print(line, flush=True)
            return
        print(message_to_yaml(sub, truncate_length=self.truncate, no_arr=a.no_arr,
                              no_str=a.no_str, flow_style=a.flow_style), end="---\n", flush=True)


def _plain(value):
    if hasattr(value, "tolist"):
        return value.tolist()
    return value


class HzVerb:
    """Print the average receiving rate to screen."""

    name = "hz"

    def add_arguments(self, parser):
        parser.description = (
            "Print the average receiving rate to screen.\n\n"
            "note:\n  This rate reflects the receiving rate on subscription, which might be "
            "affected by platform resources and QoS configuration, and may not exactly match "
            "the publisher's rate.\n  It is measured in ROS time: in simulated time when "
            "/clock is published (cpf then sets use_sim_time), else in wall time.")
        topic_argument(parser)
        parser.add_argument("--window", "-w", dest="window_size", type=positive_int,
                            default=10000, metavar="WINDOW",
                            help="window size, in # of messages, for calculating rate "
                                 "(default: 10000)")
        parser.add_argument("--filter", dest="filter_expr", default=None, metavar="EXPR",
                            help="only measure messages matching the specified Python "
                                 "expression")
        parser.add_argument("--wall-time", dest="use_wtime", action="store_true",
                            help="calculates rate using wall time which can be helpful when "
                                 "clock is not published during simulation")
        add_graph_arguments(parser)

    def main(self, args):
        from rclpy.clock import Clock, ClockType
        from rclpy.parameter import Parameter

        filter_fn = compile_filter(args.filter_expr)
        with GraphNode(args) as g:
            started = time.monotonic()
            topic = expand_topic(g.node, args.topic_name)
            type_name = wait_for_type_blocking(g, topic)
            msg_cls = message_class(type_name)
            rest = g.spin_time - (time.monotonic() - started)
            if not args.use_wtime and rest > 0:
                # the topic was found early: look for a /clock publisher for the rest of the
                # discovery spin (its endpoint may be discovered a little later)
                g.spin_for(rest, until=lambda: g.node.count_publishers(CLOCK_TOPIC) > 0)
            if not args.use_wtime and g.node.count_publishers(CLOCK_TOPIC) > 0:
                g.node.set_parameters([Parameter("use_sim_time", Parameter.Type.BOOL, True)])
                warn("(measuring in ROS time: /clock is published, so use_sim_time is on; "
                     "--wall-time to measure in wall time)")
                # let the clock subscription match and receive before measuring
                g.spin_for(g.spin_time, until=lambda: g.node.get_clock().now().nanoseconds > 0)
            clock = Clock(clock_type=ClockType.STEADY_TIME) if args.use_wtime \
                else g.node.get_clock()
            window = RateWindow(args.window_size)
            pending = []

            def callback(msg):
                if filter_fn is not None and not filter_fn(msg):
                    return
                window.add(clock.now().nanoseconds)
                pending.append(True)

            g.node.create_subscription(msg_cls, topic, callback, choose_qos(g.node, topic),
                                       raw=filter_fn is None)
            while g.ok():
                g.spin_once(0.1)
                if pending:
                    pending.clear()
                    stats = window.report()
                    if stats is not None:
                        print(format_hz(stats), flush=True)
        return 0


class BwVerb:
    """Display bandwidth used by topic."""

    name = "bw"

    def add_arguments(self, parser):
        parser.description = (
            "Display bandwidth used by topic.\n\nnote:\n  This bandwidth reflects the "
            "receiving rate on subscription (serialized CDR bytes, wall time), which might "
            "be affected by platform resources and QoS configuration, and may not exactly "
            "match the publisher's bandwidth.")
        parser.add_argument("topic_name", help="Topic name to monitor for bandwidth "
                                               "utilization")
        parser.add_argument("--window", "-w", type=positive_int, default=100, metavar="WINDOW",
                            help="maximum window size, in # of messages, for calculating "
                                 "rate (default: 100)")
        add_graph_arguments(parser)

    def main(self, args):
        with GraphNode(args) as g:
            topic = expand_topic(g.node, args.topic_name)
            msg_cls = message_class(wait_for_type_blocking(g, topic))
            window = BandwidthWindow(args.window)
            g.node.create_subscription(msg_cls, topic,
                                       lambda data: window.add(time.monotonic(), len(data)),
                                       choose_qos(g.node, topic), raw=True)
            print(f"Subscribed to [{topic}]", flush=True)
            next_print = time.monotonic() + 1.0
            while g.ok():
                g.spin_once(max(0.0, min(0.1, next_print - time.monotonic())))
                now = time.monotonic()
                if now >= next_print:
                    next_print += 1.0
                    stats = window.stats(now)
                    if stats is not None:
                        print(format_bw(stats), flush=True)
        return 0


class InfoVerb:
    """Print information about a topic."""

    name = "info"

    def add_arguments(self, parser):
        parser.add_argument("topic_name", help="Name of the ROS topic to get info "
                                               "(e.g. '/chatter')")
        parser.add_argument("--verbose", "-v", action="store_true",
                            help="Prints detailed information like the node name, node "
                                 "namespace, topic type, GUID and QoS Profile of the "
                                 "publishers and subscribers to this topic")
        add_graph_arguments(parser)

    def main(self, args):
        with GraphNode(args) as g:
            topic = expand_topic(g.node, args.topic_name)
            # until the topic is there and its endpoint counts are stable (see GraphNode.settle)
            g.settle(signature=lambda: (g.topic_types(topic), g.node.count_publishers(topic),
                                        g.node.count_subscribers(topic)),
                     ready=lambda: g.topic_types(topic) is not None)
            types = g.topic_types(topic)
            if types is None:
                return f"Unknown topic '{args.topic_name}'"
            end = "\n\n" if args.verbose else "\n"
            print(f"Type: {types[0] if len(types) == 1 else types}", end=end)
            print(f"Publisher count: {g.node.count_publishers(topic)}", end=end)
            if args.verbose:
                for info in g.node.get_publishers_info_by_topic(topic):
                    print(info, end=end)
            print(f"Subscription count: {g.node.count_subscribers(topic)}", end=end)
            if args.verbose:
                for info in g.node.get_subscriptions_info_by_topic(topic):
                    print(info, end=end)
        return 0


VERBS = [BwVerb, EchoVerb, HzVerb, InfoVerb, ListVerb]
