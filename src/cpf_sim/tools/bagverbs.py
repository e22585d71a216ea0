"""`cpf bag info|play|plot`: ros2bag's info and play verbs for cpf recordings, plus `plot`.

A recording is what the distributed run's recorder leaves (`<run>/recording/`: rosbag2
metadata.yaml version 9 + `recording_0.mcap`, see `cpf_sim.bag`). Every verb accepts the run
folder, the recording folder or the .mcap file itself.

- `info`: the text of `ros2 bag info` (Jazzy), counts read from the MCAP file itself. A
  truncated recording (a killed recorder, a cut file) is shown as far as it can be read, with a
  last line "truncated recording: read N messages up to <time> ...; metadata.yaml lists M";
  exit status 0, as it says exactly what is there.
- `play`: republishes the recorded messages (the raw CDR bytes) with the recorded timing
  (log time) scaled by `--rate`, as `ros2 bag play` does:
  * QoS as rosbag2's player chooses it: when every publisher recorded on the topic offered the
    same profile, that profile (reliable / transient local where recorded, lifespan, deadline,
    liveliness) with keep_last history; otherwise rosbag2's default (reliable, volatile), with
    a warning. cpf keeps 100 messages of history where rosbag2 keeps 10, so that a slow
    reliable subscriber does not lose messages at high playback rates.
  * `--clock [HZ]` publishes rosgraph_msgs/Clock on /clock at HZ (40 when no value is given,
    as ros2 bag play) carrying the playback's position in the recording's log time, so that
    nodes with use_sim_time follow the playback. The recorded /clock (the run's simulated
    time) is then not republished: two time bases on one topic would confuse every
    subscriber. Without `--clock` the recorded /clock is played like any other topic.
  * the player joins the graph and waits for discovery like the other graph verbs (at least
    `--spin-time` s, then until the graph is stable), so that subscribers that are already up
    are matched before the first message; then `--delay` s more, then plays;
    at the end it waits (up to 5 s) until reliable subscribers acknowledged every message.
  * a truncated recording is played as far as it can be read (with a warning).
- `plot`: `cpf_sim.bag.analyze_recording` — summary.json, series.npz and the figures
  recomputed from the recording alone (the distributed run writes its own summary.json with
  the same function, so the two are identical). Default output folder:
  `<folder holding the recording>/replot/` (for a run folder: `<run>/replot/`), or
  `replot-2/`, `replot-3/`, ... when that exists and is not empty — it never overwrites
  the run's own files. `--out DIR` writes to DIR.
"""
from __future__ import annotations

import time
from pathlib import Path

from cpf_sim.argtypes import non_negative_float, positive_float

from . import VerbError, add_graph_arguments, warn

CLOCK_TOPIC = "/clock"
CLOCK_DEFAULT_HZ = 40.0
PLAY_HISTORY_DEPTH = 100
ACK_TIMEOUT_S = 5.0


# -- shared -------------------------------------------------------------------------------------
def bag_argument(parser) -> None:
    parser.add_argument("bag_path", metavar="RUN_OR_BAG",
                        help="a run folder, its recording folder (metadata.yaml + .mcap) or "
                             "the .mcap file")


def open_recording(path: str):
    """cpf_sim.bag.open_bag, its errors as VerbError."""
    from cpf_sim.recording import RecordingError
    from cpf_sim.recording.reader import open_bag

    try:
        return open_bag(path)
    except RecordingError as e:
        raise VerbError(str(e)) from None
    except OSError as e:
        raise VerbError(f"cannot read recording {path}: {e}") from None


def recording_info(path: str):
    """(bag, cpf_sim.bag.bag_info of it), errors as VerbError."""
    from cpf_sim.recording import RecordingError
    from cpf_sim.recording.info import bag_info

    bag = open_recording(path)
    try:
        return bag, bag_info(bag)
    except RecordingError as e:
        raise VerbError(str(e)) from None


def truncation_note(bag, info=None) -> str | None:
    """The bag's 'truncated recording: ...' note, plus what metadata.yaml claimed."""
    if not bag.truncated:
        return None
    note = bag.note or "truncated recording"
    listed = (bag.metadata or {}).get("message_count")
    if listed is not None:
        note += f"; {listed} messages are listed in metadata.yaml"
    return note


# -- info ---------------------------------------------------------------------------------------
class InfoVerb:
    """Print information about a recording (as `ros2 bag info`)."""

    name = "info"

    def add_arguments(self, parser):
        bag_argument(parser)
        parser.add_argument("--topic-name", action="store_true",
                            help="Only display topic names.")
        parser.add_argument("--sort", choices=("name", "type", "count"), default="name",
                            help="Configuration for sorting of output. By default sorts by "
                                 "topic name")

    def main(self, args):
        from cpf_sim.recording.info import format_bag_info

        bag, info = recording_info(args.bag_path)
        key = {"name": lambda t: t.name, "type": lambda t: (t.type, t.name),
               "count": lambda t: (t.count, t.name)}[args.sort]
        info.topics = sorted(info.topics, key=key)
        if args.topic_name:
            for t in info.topics:
                print(t.name)
            note = truncation_note(bag)
            if note:
                warn(note)
            return 0
        text = format_bag_info(info)
        note = truncation_note(bag)
        if note and info.note and text.endswith(info.note):
            text = text[: -len(info.note)] + note
        print(text)
        return 0


# -- play ---------------------------------------------------------------------------------------
def _duration_from(d):
    """{sec, nsec} -> rclpy Duration, or None for rmw's 'infinite' / unset (leave default)."""
    from rclpy.duration import Duration

    if not d:
        return None
    ns = int(d.get("sec", 0)) * 1_000_000_000 + int(d.get("nsec", 0))
    if ns <= 0 or ns >= 2**63 - 1:
        return None
    return Duration(nanoseconds=ns)


def qos_for_playback(topic: str, profiles: list[dict]):
    """rosbag2's Rosbag2QoS::adapt_offer_to_recorded_offers: the recorded profile when all
    publishers offered the same, else the default (reliable, volatile), keep_last history."""
    from rclpy.qos import (DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile,
                           ReliabilityPolicy)

    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=PLAY_HISTORY_DEPTH,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.VOLATILE)
    if not profiles:
        return qos
    first = profiles[0]
    if any(p != first for p in profiles[1:]):
        warn(f"WARNING: topic {topic} was recorded with different QoS profiles from its "
             f"publishers; playing it with the default profile (reliable, volatile)")
        return qos
    rel = {"reliable": ReliabilityPolicy.RELIABLE,
           "best_effort": ReliabilityPolicy.BEST_EFFORT}.get(str(first.get("reliability")))
    if rel is not None:
        qos.reliability = rel
    dur = {"transient_local": DurabilityPolicy.TRANSIENT_LOCAL,
           "volatile": DurabilityPolicy.VOLATILE}.get(str(first.get("durability")))
    if dur is not None:
        qos.durability = dur
    live = {"automatic": LivelinessPolicy.AUTOMATIC,
            "manual_by_topic": LivelinessPolicy.MANUAL_BY_TOPIC}.get(
        str(first.get("liveliness")))
    if live is not None:
        qos.liveliness = live
    for key in ("deadline", "lifespan", "liveliness_lease_duration"):
        value = _duration_from(first.get(key))
        if value is not None:
            setattr(qos, key, value)
    return qos


class PlayVerb:
    """Play back ROS data from a recording (as `ros2 bag play`)."""

    name = "play"

    def add_arguments(self, parser):
        bag_argument(parser)
        parser.add_argument("-r", "--rate", type=positive_float, default=1.0,
                            help="rate at which to play back messages. Valid range > 0.0.")
        parser.add_argument("--topics", type=str, default=[], nargs="+", metavar="TOPIC",
                            help="topics to replay, separated by space. If none specified, "
                                 "all topics will be replayed.")
        parser.add_argument("-l", "--loop", action="store_true",
                            help="enables loop playback when playing a recording: it starts "
                                 "back at the beginning on reaching the end and plays "
                                 "indefinitely.")
        parser.add_argument("--clock", type=positive_float, nargs="?", const=CLOCK_DEFAULT_HZ,
                            default=None, metavar="HZ",
                            help="publish to /clock at a specific frequency in Hz, to act as a "
                                 f"ROS Time Source (default when given: {CLOCK_DEFAULT_HZ:g}). "
                                 "The recorded /clock is then not republished.")
        parser.add_argument("-d", "--delay", type=non_negative_float, default=0.0,
                            metavar="S",
                            help="sleep duration before play (each loop), in seconds")
        parser.add_argument("--start-offset", type=non_negative_float, default=0.0,
                            metavar="S",
                            help="start the playback this many seconds into the recording")
        parser.add_argument("--playback-duration", type=positive_float, default=None,
                            metavar="S",
                            help="playback duration, in seconds (recording time). Default: "
                                 "to the end")
        add_graph_arguments(parser)

    # -- preparation (no ROS) --------------------------------------------------------------------
    @staticmethod
    def select_topics(bag, info, requested: list[str], clock: bool) -> list:
        """The TopicInfo of the topics to play, in name order; VerbError for an unknown one."""
        by_name = {t.name: t for t in info.topics}
        if requested:
            unknown = [t for t in requested if t not in by_name]
            if unknown:
                raise VerbError(f"unknown topic{'s' if len(unknown) > 1 else ''} in --topics: "
                                f"{', '.join(unknown)} (the recording {bag.path} has: "
                                f"{', '.join(sorted(by_name))})")
            if clock and CLOCK_TOPIC in requested:
                raise VerbError("--clock publishes /clock itself: leave /clock out of --topics "
                                "(or play the recorded /clock without --clock)")
            chosen = [by_name[t] for t in dict.fromkeys(requested)]
        else:
            chosen = [t for t in info.topics if not (clock and t.name == CLOCK_TOPIC)]
            if clock and CLOCK_TOPIC in by_name:
                warn("(--clock: the recorded /clock is not republished; /clock carries the "
                     "playback's position in the recording's log time)")
        return sorted(chosen, key=lambda t: t.name)

    def main(self, args):
        from cpf_msgs_py.yaml_dump import MessageTypeError, get_message_class

        from . import GraphNode
        from .rates import NS, PlaybackClock

        bag, info = recording_info(args.bag_path)
        note = truncation_note(bag)
        if note:
            warn(f"WARNING: {note} — playing what could be read")
        chosen = self.select_topics(bag, info, args.topics, args.clock is not None)
        classes = {}
        for t in chosen:
            try:
                if not t.type:
                    raise MessageTypeError(f"the recording names no type for {t.name}")
                classes[t.name] = get_message_class(t.type)
            except MessageTypeError as e:
                if args.topics:
                    raise VerbError(f"cannot play {t.name}: {e}") from None
                warn(f"WARNING: skipping {t.name}: {e}")
        chosen = [t for t in chosen if t.name in classes]
        if not chosen:
            raise VerbError(f"nothing to play: the recording {bag.path} has no playable topic")

        begin_ns = info.start_ns + round(args.start_offset * NS)
        if info.message_count and begin_ns > info.end_ns:
            raise VerbError(f"--start-offset {args.start_offset:g} s is past the end of the "
                            f"recording (duration {info.duration_ns / NS:.3f} s)")
        until_ns = None if args.playback_duration is None \
            else begin_ns + round(args.playback_duration * NS)
        last_ns = info.end_ns if until_ns is None else min(info.end_ns, until_ns)
        total = sum(t.count for t in chosen)

        with GraphNode(args) as g:
            from rclpy.duration import Duration
            from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile,
                                   ReliabilityPolicy)

            pubs = {t.name: g.node.create_publisher(
                classes[t.name], t.name, qos_for_playback(t.name, t.offered_qos_profiles))
                for t in chosen}
            clock_pub = None
            period = None
            if args.clock is not None:
                from rosgraph_msgs.msg import Clock

                # reliable: matches both best-effort (rclpy's, rclcpp's TimeSource) and
                # reliable /clock subscriptions (the run's nodes)
                clock_pub = g.node.create_publisher(
                    Clock, CLOCK_TOPIC, QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                                                   reliability=ReliabilityPolicy.RELIABLE,
                                                   durability=DurabilityPolicy.VOLATILE))
                period = PlaybackClock.tick_period(args.clock)

                def publish_clock(t_ns):
                    msg = Clock()
                    msg.clock.sec, msg.clock.nanosec = divmod(int(t_ns), NS)
                    clock_pub.publish(msg)

            # match the subscribers that are already up (an empty graph is fine: no waiting
            # for a first node as the list verbs do)
            g.settle(ready=lambda: True)
            print(f"Playing {bag.path}: {total} messages on {len(chosen)} topic"
                  f"{'s' if len(chosen) != 1 else ''}, {(last_ns - begin_ns) / NS:.3f} s of "
                  f"recording at rate {args.rate:g}"
                  + (f", /clock at {args.clock:g} Hz" if clock_pub else "")
                  + (", looping" if args.loop else ""), flush=True)
            wanted = [t.name for t in chosen]
            published = 0
            started = time.monotonic()
            while True:
                if args.delay > 0:
                    time.sleep(args.delay)
                pc = PlaybackClock(begin_ns, args.rate, time.monotonic())
                next_tick = None
                if clock_pub is not None:
                    publish_clock(begin_ns)
                    next_tick = pc.wall_start + period

                def wait_until(due: float) -> None:
                    nonlocal next_tick
                    while True:
                        now = time.monotonic()
                        if next_tick is not None and now >= next_tick:
                            publish_clock(min(max(pc.now_ns(now), begin_ns), last_ns))
                            next_tick += period
                            if next_tick < now:         # fell behind: do not burst
                                next_tick = now + period
                            continue
                        if now >= due:
                            return
                        wake = due if next_tick is None else min(due, next_tick)
                        time.sleep(max(0.0, wake - now))

                for topic, _type, t_ns, data in bag.messages(wanted):
                    if t_ns < begin_ns:
                        continue
                    if until_ns is not None and t_ns > until_ns:
                        break
                    wait_until(pc.due(t_ns))
                    pubs[topic].publish(data)
                    published += 1
                if clock_pub is not None:
                    wait_until(pc.due(last_ns))
                    publish_clock(last_ns)
                if not args.loop:
                    break
            played_s = time.monotonic() - started
            for pub in list(pubs.values()) + ([clock_pub] if clock_pub else []):
                pub.wait_for_all_acked(Duration(seconds=ACK_TIMEOUT_S))
            print(f"Published {published} messages in {played_s:.3f} s", flush=True)
        return 0


# -- plot ---------------------------------------------------------------------------------------
def default_plot_dir(bag) -> Path:
    """`<folder holding the recording>/replot`, or replot-2, replot-3, ... when that is taken."""
    rec_dir = bag.directory if bag.directory is not None else bag.files[0].path.parent
    base = rec_dir.resolve().parent
    candidate = base / "replot"
    k = 1
    while candidate.exists() and (not candidate.is_dir() or any(candidate.iterdir())):
        k += 1
        candidate = base / f"replot-{k}"
    return candidate


class PlotVerb:
    """Recompute a run's summary.json, series and figures from its recording alone."""

    name = "plot"

    def add_arguments(self, parser):
        bag_argument(parser)
        parser.add_argument("--out", "-o", metavar="DIR", default=None,
                            help="output folder (default: replot/ next to the recording "
                                 "folder, i.e. <run>/replot/; replot-2/, ... when that is not "
                                 "empty: the run's own files are never overwritten)")
        parser.add_argument("--base-dir", metavar="DIR", default=None,
                            help="folder the scenario's relative file names are resolved "
                                 "against (default: as the run resolved them)")

    def main(self, args):
        import json

        from cpf_sim.recording import RecordingError
        from cpf_sim.recording.rebuild import analyze_recording

        bag = open_recording(args.bag_path)
        note = truncation_note(bag)
        out = Path(args.out) if args.out else default_plot_dir(bag)
        if out.exists() and not out.is_dir():
            raise VerbError(f"--out {out} is a file")
        try:
            summary = analyze_recording(bag, out, base_dir=args.base_dir)
        except RecordingError as e:
            raise VerbError(f"cannot rebuild the run: {e}") from None
        if note:
            warn(f"WARNING: {note} (the run could still be rebuilt from it)")
        files = sorted(p.name for p in out.iterdir() if p.is_file())
        print(f"Wrote {out}: {', '.join(files)}")
        keys = ("scenario", "mode", "t_final", "steps", "tx_total", "lost_total",
                "estimate_bound_violations", "broadcast_fraction")
        print(json.dumps({k: summary[k] for k in keys if k in summary}))
        return 0


VERBS = [InfoVerb, PlayVerb, PlotVerb]
