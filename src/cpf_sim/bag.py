"""Recordings: rosbag2-layout MCAP bags, written by the recorder node, read by everything else.

Layout (what `ros2 bag record -s mcap` writes on Jazzy, rosbag2 metadata version 9)::

    <bag>/metadata.yaml        rosbag2_bagfile_information, version 9
    <bag>/<bag name>_0.mcap    profile "ros2"; schemas "ros2msg"; messages "cdr"

* Every channel carries the metadata rosbag2_storage_mcap writes: `offered_qos_profiles` (the
  YAML text of the publishers' QoS list, policies as strings, durations as {sec, nsec}) and
  `topic_type_hash` (RIHS01). In metadata.yaml (version 9) `offered_qos_profiles` is the same
  list as a YAML *sequence*, not a string: Jazzy's rosbag2 refuses a string there.
* log_time = receive time (ns since the epoch, system clock), publish_time = the publisher's
  source timestamp when the middleware reports it.
* The writer closes a chunk at least every `flush()` (the recorder calls it twice a second), so
  a killed recorder leaves every message up to its last flush readable; such a file has no
  summary section and `open_bag` reads it linearly ("truncated recording: read N messages up
  to <time>").

Reading is ROS-free except `decode` (and `series_from_bag`, which decodes), which need the
generated message classes (rclpy is imported lazily there).

`analyze_recording` rebuilds the run's `RunSeries` from the recording alone (`/cpf/scenario`
gives the scenario) and writes the run folder's summary.json, series.npz and figures through the
same code as the in-process mode (`cpf_sim.rundir.write_run_folder`), so a distributed run and a
re-plot of its recording produce identical summary.json.
"""
from __future__ import annotations

import datetime as _dt
import heapq
import os
import struct
import zlib
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Iterator, Mapping

import yaml

__all__ = [
    "RecordingError", "NotARecording", "IncompleteRecording",
    "BagWriter", "Bag", "open_bag", "iter_messages", "decode",
    "TopicInfo", "BagInfo", "bag_info", "format_bag_info",
    "qos_to_dict", "offered_qos_yaml", "parse_offered_qos",
    "series_from_bag", "analyze_recording",
    "METADATA_FILE", "METADATA_VERSION", "ROS_DISTRO",
]

METADATA_FILE = "metadata.yaml"
METADATA_VERSION = 9
ROS_DISTRO = "jazzy"
STORAGE_ID = "mcap"
MCAP_MAGIC = b"\x89MCAP0\r\n"
LIBRARY = "cpf recorder (mcap python)"

# the run's topics (cpf_msgs_py.topics holds the same names; kept literal here so that reading a
# recording does not depend on anything but this module)
SCENARIO_TOPIC = "/cpf/scenario"
STEP_TOPIC = "/cpf/step"
CONTROL_TOPIC = "/cpf/control"
RELAY_STATS_TOPIC = "/relay/stats"
STATUS_TYPE = "cpf_msgs/msg/VehicleStatus"
PACKET_TYPE = "cpf_msgs/msg/CoordinationPacket"
RUN_STATES = {0: "RUNNING", 1: "DONE", 2: "ABORTED"}

_NS = 1_000_000_000
_INT64_MAX = 2**63 - 1


class RecordingError(ValueError):
    """A recording cannot be read or does not hold what is asked of it."""


class NotARecording(RecordingError):
    pass


class IncompleteRecording(RecordingError):
    pass


# ------------------------------------------------------------------------------------ QoS
def _policy_name(value: Any) -> str:
    """An rclpy policy enum (or int / str) -> rmw's string ('reliable', 'keep_all', ...)."""
    if isinstance(value, str):
        return value.lower()
    name = getattr(value, "name", None)
    if name is None:
        raise TypeError(f"not a QoS policy value: {value!r}")
    return name.lower()


def _duration(value: Any) -> dict:
    """rclpy Duration / rmw time {sec, nsec} / int nanoseconds -> {'sec': s, 'nsec': ns}."""
    if isinstance(value, Mapping):
        return {"sec": int(value["sec"]), "nsec": int(value["nsec"])}
    ns = value.nanoseconds if hasattr(value, "nanoseconds") else int(value)
    return {"sec": ns // _NS, "nsec": ns % _NS}


def qos_to_dict(profile: Any) -> dict:
    """One QoS profile in rosbag2's (metadata version 9) form.

    `profile`: an rclpy `QoSProfile` (e.g. `TopicEndpointInfo.qos_profile`) or a mapping with
    rosbag2's keys. Infinite durations come out as {sec: 9223372036, nsec: 854775807}, as rmw
    reports them; history of a discovered endpoint is 'unknown' with depth 0 (DDS discovery
    does not carry it), exactly what rosbag2 records.
    """
    if isinstance(profile, Mapping):
        get = profile.__getitem__
    else:
        def get(key):
            return getattr(profile, key)
    return {
        "history": _policy_name(get("history")),
        "depth": int(get("depth")),
        "reliability": _policy_name(get("reliability")),
        "durability": _policy_name(get("durability")),
        "deadline": _duration(get("deadline")),
        "lifespan": _duration(get("lifespan")),
        "liveliness": _policy_name(get("liveliness")),
        "liveliness_lease_duration": _duration(get("liveliness_lease_duration")),
        "avoid_ros_namespace_conventions": bool(get("avoid_ros_namespace_conventions")),
    }


def offered_qos_yaml(profiles: Iterable[Any]) -> str:
    """The `offered_qos_profiles` channel-metadata text: a YAML list of `qos_to_dict` entries
    (block style, keys in rosbag2's order), '' for no profile."""
    items = [qos_to_dict(p) for p in profiles]
    if not items:
        return ""
    return yaml.safe_dump(items, sort_keys=False, default_flow_style=False)


def parse_offered_qos(value: str | list | None) -> list[dict]:
    """`offered_qos_profiles` as stored (YAML text, or an already parsed list) -> list of dicts."""
    if not value:
        return []
    items = yaml.safe_load(value) if isinstance(value, str) else value
    return [dict(x) for x in (items or [])]


# ------------------------------------------------------------------------------------ writer
class BagWriter:
    """Writes one rosbag2-layout bag directory: `<dir>/<dir name>_0.mcap` + `metadata.yaml`.

        w = BagWriter("run/recording")
        cid = w.add_topic("/cpf/step", "cpf_msgs/msg/Step", offered_qos_yaml(infos))
        w.write(cid, cdr_bytes, log_time_ns, publish_time_ns)
        w.close()

    `write` is the hot path (a few microseconds): it appends to the current chunk; a chunk is
    written out when it reaches `chunk_size` bytes or at the next `flush()`. `close()` writes
    the MCAP summary (statistics, indexes) and metadata.yaml; it is idempotent.
    """

    def __init__(self, directory: Path | str, *, chunk_size: int = 256 * 1024,
                 custom_data: Mapping[str, str] | None = None, ros_distro: str = ROS_DISTRO):
        from mcap.well_known import Profile
        from mcap.writer import CompressionType, Writer

        self.directory = Path(directory)
        if self.directory.exists():
            if not self.directory.is_dir():
                raise FileExistsError(f"cannot record into {self.directory}: it is a file")
            clash = [p.name for p in self.directory.iterdir()
                     if p.name == METADATA_FILE or p.suffix == ".mcap"]
            if clash:
                raise FileExistsError(f"cannot record into {self.directory}: it already holds "
                                      f"a recording ({', '.join(sorted(clash))})")
        self.directory.mkdir(parents=True, exist_ok=True)
        self.file_name = f"{self.directory.name}_0.mcap"
        self.path = self.directory / self.file_name
        self.custom_data = {str(k): str(v) for k, v in (custom_data or {}).items()}
        self.ros_distro = ros_distro
        self._stream = open(self.path, "wb")
        self._mcap = Writer(self._stream, chunk_size=chunk_size,
                            compression=CompressionType.NONE)
        self._mcap.start(profile=Profile.ROS2, library=LIBRARY)
        # mcap's Writer closes a chunk only when it is full; flush() closes it early
        self._finalize_chunk = getattr(self._mcap, "_Writer__finalize_chunk", None)
        self._stream.flush()
        self._schemas: dict[str, int] = {}
        self.topics: list[dict] = []            # per channel id - 1: name, type, qos, hash
        self.counts: list[int] = []             # per channel id - 1
        self.message_count = 0
        self.first_ns = _INT64_MAX
        self.last_ns = -1
        self.closed = False

    # -- setup -------------------------------------------------------------------------------
    def add_topic(self, name: str, type_name: str, offered_qos_yaml: str = "",
                  type_description_hash: str | None = None) -> int:
        """Register a topic (one MCAP channel); returns its channel id (1, 2, ...)."""
        from cpf_msgs_py.schema import (MessageDefinitionNotFound, ros2msg_schema,
                                        type_description_hash as rihs01)

        if any(t["name"] == name for t in self.topics):
            raise ValueError(f"topic {name} is already registered")
        if type_name not in self._schemas:
            try:
                text = ros2msg_schema(type_name)
                self._schemas[type_name] = self._mcap.register_schema(
                    name=type_name, encoding="ros2msg", data=text.encode())
            except MessageDefinitionNotFound:
                self._schemas[type_name] = 0       # no schema: readers see raw CDR only
        if type_description_hash is None:
            try:
                type_description_hash = rihs01(type_name)
            except MessageDefinitionNotFound:
                type_description_hash = ""
        cid = self._mcap.register_channel(
            topic=name, message_encoding="cdr", schema_id=self._schemas[type_name],
            metadata={"offered_qos_profiles": offered_qos_yaml,
                      "topic_type_hash": type_description_hash})
        if cid != len(self.topics) + 1:
            raise RuntimeError(f"unexpected MCAP channel id {cid}")
        self.topics.append({"name": name, "type": type_name, "qos": offered_qos_yaml,
                            "hash": type_description_hash})
        self.counts.append(0)
        return cid

    # -- hot path ----------------------------------------------------------------------------
    def write(self, channel_id: int, data: bytes, log_time_ns: int,
              publish_time_ns: int | None = None) -> None:
        self._mcap.add_message(channel_id, log_time_ns, data,
                               log_time_ns if publish_time_ns is None else publish_time_ns)
        self.counts[channel_id - 1] += 1
        self.message_count += 1
        if log_time_ns < self.first_ns:
            self.first_ns = log_time_ns
        if log_time_ns > self.last_ns:
            self.last_ns = log_time_ns

    def flush(self) -> None:
        """Write the pending chunk and flush the file, so that everything so far survives a
        kill of the process."""
        if self.closed:
            return
        if self._finalize_chunk is not None:
            self._finalize_chunk()
        self._stream.flush()

    # -- end ---------------------------------------------------------------------------------
    def metadata(self) -> dict:
        """The rosbag2_bagfile_information mapping (version 9) of what was written."""
        start = self.first_ns if self.message_count else 0
        duration = (self.last_ns - self.first_ns) if self.message_count else 0
        return {
            "version": METADATA_VERSION,
            "storage_identifier": STORAGE_ID,
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": self.message_count,
            "topics_with_message_count": [
                {"topic_metadata": {"name": t["name"], "type": t["type"],
                                    "serialization_format": "cdr",
                                    "offered_qos_profiles": parse_offered_qos(t["qos"]),
                                    "type_description_hash": t["hash"]},
                 "message_count": self.counts[i]}
                for i, t in enumerate(self.topics)],
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [self.file_name],
            "files": [{"path": self.file_name,
                       "starting_time": {"nanoseconds_since_epoch": start},
                       "duration": {"nanoseconds": duration},
                       "message_count": self.message_count}],
            "custom_data": dict(self.custom_data) or None,
            "ros_distro": self.ros_distro,
        }

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        info = self.metadata()
        text = yaml.safe_dump(info, sort_keys=False, default_flow_style=False)
        # as rosbag2_storage_mcap: the bag metadata also travels inside the MCAP file
        self._mcap.add_metadata("rosbag2", {"serialized_metadata": text,
                                            "ROS_DISTRO": self.ros_distro})
        self._mcap.finish()
        self._stream.close()
        tmp = self.directory / (METADATA_FILE + ".tmp")
        tmp.write_text(yaml.safe_dump({"rosbag2_bagfile_information": info}, sort_keys=False,
                                      default_flow_style=False))
        os.replace(tmp, self.directory / METADATA_FILE)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


# ------------------------------------------------------------------------------------ reading
def _format_duration(ns: int) -> str:
    """rosbag2's 'seconds.nanoseconds' (9 digits)."""
    s, frac = divmod(int(ns), _NS)
    return f"{s}.{frac:09d}"


def format_time_point(ns: int) -> str:
    """As `ros2 bag info`: 'Dec 13 2025 02:37:01.123456789 (1765593421.123456789)', local time."""
    s, frac = divmod(int(ns), _NS)
    d = _dt.datetime.fromtimestamp(s)
    return (f"{d:%b} {d.day:2d} {d.year} {d:%H:%M:%S}.{frac:09d} "
            f"({_format_duration(ns)})")


class _McapFile:
    """One .mcap file: its channels, schemas and counts, from the summary section when the file
    is complete, or from a linear read of whatever can be read when it is not."""

    _READ_ERRORS: tuple = (EOFError, struct.error, zlib.error, ValueError, IndexError,
                           KeyError, UnicodeDecodeError, MemoryError)

    def __init__(self, path: Path):
        from mcap.exceptions import McapError

        self.path = path
        self.size = path.stat().st_size
        with open(path, "rb") as f:
            head = f.read(len(MCAP_MAGIC))
            if head != MCAP_MAGIC:
                raise NotARecording(f"not a recording: {path} (not an MCAP file)")
            f.seek(max(0, self.size - len(MCAP_MAGIC)))
            tail = f.read()
        self.schemas: dict = {}
        self.channels: dict = {}
        self.counts: dict[int, int] = defaultdict(int)
        self.metadata_records: dict[str, dict] = {}
        self.message_count = 0
        self.start_ns = self.end_ns = 0
        self.truncated = False
        self.note: str | None = None
        self._messages: list | None = None      # (log, publish, channel id, data) when scanned
        summary = None
        if tail == MCAP_MAGIC and self.size > 2 * len(MCAP_MAGIC):
            try:
                summary = self._read_summary()
            except (McapError, *self._READ_ERRORS):
                summary = None
        if summary is not None and summary.statistics is not None:
            st = summary.statistics
            self.schemas, self.channels = dict(summary.schemas), dict(summary.channels)
            self.counts.update(st.channel_message_counts)
            self.message_count = st.message_count
            self.start_ns, self.end_ns = st.message_start_time, st.message_end_time
        else:
            self._scan()

    def _read_summary(self):
        from mcap.reader import SeekingReader

        with open(self.path, "rb") as f:
            reader = SeekingReader(f)
            summary = reader.get_summary()
            if summary is not None:
                for m in reader.iter_metadata():
                    self.metadata_records[m.name] = dict(m.metadata)
            return summary

    def _scan(self) -> None:
        """Read every record that can be read, in file order (a truncated file ends in the
        middle of a record: everything before it is kept)."""
        from mcap.exceptions import McapError
        from mcap.records import Channel, Footer, Message, Metadata, Schema
        from mcap.stream_reader import StreamReader

        messages = []
        complete = False
        with open(self.path, "rb") as f:
            try:
                for rec in StreamReader(f, skip_magic=False).records:
                    if isinstance(rec, Message):
                        messages.append((rec.log_time, rec.publish_time, rec.channel_id,
                                         bytes(rec.data)))
                    elif isinstance(rec, Channel):
                        self.channels[rec.id] = rec
                    elif isinstance(rec, Schema):
                        self.schemas[rec.id] = rec
                    elif isinstance(rec, Metadata):
                        self.metadata_records[rec.name] = dict(rec.metadata)
                    elif isinstance(rec, Footer):
                        complete = True
            except (McapError, *self._READ_ERRORS):
                complete = False
        # messages of channels whose Channel record was lost cannot be attributed
        messages = [m for m in messages if m[2] in self.channels]
        messages.sort(key=lambda m: m[0])      # stable: file order among equal log times
        self._messages = messages
        for m in messages:
            self.counts[m[2]] += 1
        self.message_count = len(messages)
        if messages:
            self.start_ns, self.end_ns = messages[0][0], messages[-1][0]
        if not complete:
            self.truncated = True
            if messages:
                self.note = (f"truncated recording: read {len(messages)} messages up to "
                             f"{format_time_point(self.end_ns)} "
                             f"({(self.end_ns - self.start_ns) / 1e9:.3f} s after its start)")
            else:
                self.note = "truncated recording: read 0 messages"

    def type_of(self, channel) -> str:
        schema = self.schemas.get(channel.schema_id)
        return schema.name if schema is not None else ""

    def iter(self, topics: set[str] | None) -> Iterator[tuple]:
        """(log_time, topic, type, data, publish_time) in log-time order."""
        if self._messages is not None:
            for log, pub, cid, data in self._messages:
                ch = self.channels[cid]
                if topics is None or ch.topic in topics:
                    yield log, ch.topic, self.type_of(ch), data, pub
            return
        from mcap.reader import SeekingReader

        with open(self.path, "rb") as f:
            reader = SeekingReader(f)
            for schema, ch, msg in reader.iter_messages(
                    topics=sorted(topics) if topics is not None else None, log_time_order=True):
                yield (msg.log_time, ch.topic, schema.name if schema is not None else "",
                       bytes(msg.data), msg.publish_time)


@dataclass
class Bag:
    """An opened recording (see `open_bag`)."""

    path: Path                       # what was asked for
    directory: Path | None           # the bag directory (None for a bare .mcap)
    files: list[_McapFile]
    metadata: dict | None            # rosbag2_bagfile_information from metadata.yaml, if any

    @property
    def truncated(self) -> bool:
        return any(f.truncated for f in self.files)

    @property
    def note(self) -> str | None:
        """'truncated recording: read N messages up to <time> ...' when a file is truncated."""
        notes = [f.note for f in self.files if f.note]
        return "; ".join(notes) if notes else None

    @property
    def message_count(self) -> int:
        return sum(f.message_count for f in self.files)

    @property
    def custom_data(self) -> dict:
        if self.metadata and self.metadata.get("custom_data"):
            return dict(self.metadata["custom_data"])
        for f in self.files:
            text = f.metadata_records.get("rosbag2", {}).get("serialized_metadata")
            if text:
                try:
                    data = yaml.safe_load(text) or {}
                except yaml.YAMLError:
                    continue
                if data.get("custom_data"):
                    return dict(data["custom_data"])
        return {}

    def topics(self) -> dict[str, str]:
        """topic -> type of every channel."""
        out = {}
        for f in self.files:
            for ch in f.channels.values():
                out.setdefault(ch.topic, f.type_of(ch))
        return out

    def messages(self, topics: Iterable[str] | None = None,
                 with_publish_time: bool = False) -> Iterator[tuple]:
        """(topic, type_name, log_time_ns, data) in log-time order (plus publish_time_ns)."""
        wanted = None if topics is None else set(topics)
        its = [f.iter(wanted) for f in self.files]
        merged = its[0] if len(its) == 1 else heapq.merge(*its, key=lambda m: m[0])
        for log, topic, type_name, data, pub in merged:
            if with_publish_time:
                yield topic, type_name, log, data, pub
            else:
                yield topic, type_name, log, data


def _read_metadata(directory: Path) -> dict:
    path = directory / METADATA_FILE
    try:
        doc = yaml.safe_load(path.read_text())
        info = doc["rosbag2_bagfile_information"]
        if not isinstance(info, dict):
            raise TypeError("rosbag2_bagfile_information is not a mapping")
        return info
    except (OSError, yaml.YAMLError, KeyError, TypeError) as exc:
        raise NotARecording(f"not a recording: {directory} (unreadable {METADATA_FILE}: "
                            f"{exc})") from None


def open_bag(path: Path | str) -> Bag:
    """Open a recording: a run folder (its `recording/`), a bag directory (metadata.yaml +
    .mcap, or only the .mcap a killed recorder left) or a bare .mcap file.

    Raises NotARecording ("not a recording: <path> (no metadata.yaml or .mcap)") otherwise. A
    truncated MCAP is read as far as it goes: `bag.truncated` is set and `bag.note` says
    "truncated recording: read N messages up to <time>".
    """
    if isinstance(path, Bag):
        return path
    path = Path(path)
    if not path.exists():
        raise NotARecording(f"not a recording: {path} (no such file or directory)")
    if path.is_file():
        if path.suffix != ".mcap":
            raise NotARecording(f"not a recording: {path} (not a .mcap file or a bag "
                                f"directory)")
        return Bag(path, None, [_McapFile(path)], None)
    if (path / METADATA_FILE).is_file():
        meta = _read_metadata(path)
        names = meta.get("relative_file_paths") or [f["path"] for f in meta.get("files", [])]
        files = [path / Path(n).name for n in names]
        missing = [str(f) for f in files if not f.is_file()]
        if missing or not files:
            raise NotARecording(f"not a recording: {path} ({METADATA_FILE} names missing "
                                f"files: {', '.join(missing) or 'none listed'})")
        return Bag(path, path, [_McapFile(f) for f in files], meta)
    mcaps = sorted(path.glob("*.mcap"))
    if mcaps:
        return Bag(path, path, [_McapFile(f) for f in mcaps], None)
    if (path / "recording").is_dir():
        bag = open_bag(path / "recording")
        bag.path = path
        return bag
    raise NotARecording(f"not a recording: {path} (no {METADATA_FILE} or .mcap)")


def iter_messages(path: Path | str | Bag, topics: Iterable[str] | None = None
                  ) -> Iterator[tuple[str, str, int, bytes]]:
    """(topic, type_name, log_time_ns, data_bytes) of a recording, in log-time order."""
    return open_bag(path).messages(topics)


_CLASSES: dict[str, Any] = {}


def decode(type_name: str, data: bytes):
    """CDR bytes -> a message instance (needs the generated classes; imports rclpy)."""
    cls = _CLASSES.get(type_name)
    if cls is None:
        from cpf_msgs_py.yaml_dump import get_message_class
        cls = _CLASSES[type_name] = get_message_class(type_name)
    from rclpy.serialization import deserialize_message
    return deserialize_message(data, cls)


# ------------------------------------------------------------------------------------ info
@dataclass
class TopicInfo:
    name: str
    type: str
    count: int
    serialization_format: str
    offered_qos_profiles: list[dict] = field(default_factory=list)
    type_description_hash: str = ""


@dataclass
class BagInfo:
    """What `ros2 bag info` prints, with counts taken from the MCAP file(s) themselves."""

    path: Path
    files: list[str]                  # relative file paths
    bag_size: int                     # bytes (the directory's files, as rosbag2 counts)
    storage_id: str
    ros_distro: str
    start_ns: int
    end_ns: int
    message_count: int
    topics: list[TopicInfo]           # sorted by name, as `ros2 bag info` sorts by default
    truncated: bool = False
    note: str | None = None
    metadata_message_count: int | None = None   # what metadata.yaml claims, when present
    services: int = 0

    @property
    def duration_ns(self) -> int:
        return self.end_ns - self.start_ns if self.message_count else 0

    def topic(self, name: str) -> TopicInfo:
        for t in self.topics:
            if t.name == name:
                return t
        raise KeyError(name)


def bag_info(path: Path | str | Bag) -> BagInfo:
    bag = open_bag(path)
    if bag.directory is not None:
        size = sum(p.stat().st_size for p in bag.directory.iterdir() if p.is_file())
        if bag.metadata is not None:
            files = list(bag.metadata.get("relative_file_paths")
                         or [f.path.name for f in bag.files])
        else:
            files = [f.path.name for f in bag.files]
    else:
        size = bag.files[0].size
        files = [str(bag.path)]
    meta_topics = {}
    if bag.metadata is not None:
        for t in bag.metadata.get("topics_with_message_count", []):
            meta_topics[t["topic_metadata"]["name"]] = t["topic_metadata"]
    per_topic: dict[str, TopicInfo] = {}
    for f in bag.files:
        for cid, ch in f.channels.items():
            ti = per_topic.get(ch.topic)
            if ti is None:
                qos = parse_offered_qos(ch.metadata.get("offered_qos_profiles"))
                tm = meta_topics.get(ch.topic, {})
                if not qos and tm:
                    qos = parse_offered_qos(tm.get("offered_qos_profiles"))
                ti = per_topic[ch.topic] = TopicInfo(
                    ch.topic, f.type_of(ch) or tm.get("type", ""), 0, ch.message_encoding, qos,
                    ch.metadata.get("topic_type_hash") or tm.get("type_description_hash", ""))
            ti.count += f.counts.get(cid, 0)
    counted = [f for f in bag.files if f.message_count]
    start = min((f.start_ns for f in counted), default=0)
    end = max((f.end_ns for f in counted), default=0)
    distro = (bag.metadata or {}).get("ros_distro") or next(
        (f.metadata_records.get("rosbag2", {}).get("ROS_DISTRO") for f in bag.files
         if f.metadata_records.get("rosbag2", {}).get("ROS_DISTRO")), "") or "unknown"
    storage = (bag.metadata or {}).get("storage_identifier") or STORAGE_ID
    return BagInfo(
        path=bag.path, files=files, bag_size=size, storage_id=storage, ros_distro=distro,
        start_ns=start, end_ns=end, message_count=bag.message_count,
        topics=sorted(per_topic.values(), key=lambda t: t.name), truncated=bag.truncated,
        note=bag.note,
        metadata_message_count=(bag.metadata or {}).get("message_count"))


def _format_file_size(n: int) -> str:
    size, units, i = float(n), ["B", "KiB", "MiB", "GiB", "TiB"], 0
    while size >= 1024 and i < 4:
        size /= 1024
        i += 1
    return f"{size:.{0 if i == 0 else 1}f} {units[i]}"


def format_bag_info(info: BagInfo) -> str:
    """The text `ros2 bag info` (Jazzy) prints, line for line (rosbag2_py's
    format_bag_meta_data): it starts with an empty line and ends with 'Service information: '
    (no newline: print() it). A truncated recording adds a last line saying so."""
    pad = " " * 19
    out = ["", "Files:             " + (info.files[0] if info.files else "")]
    out += [pad + f for f in info.files[1:]]
    out.append("Bag size:          " + _format_file_size(info.bag_size))
    out.append("Storage id:        " + info.storage_id)
    out.append("ROS Distro:        " + (info.ros_distro or "unknown"))
    out.append("Duration:          " + _format_duration(info.duration_ns) + "s")
    out.append("Start:             " + format_time_point(info.start_ns))
    out.append("End:               " + format_time_point(info.start_ns + info.duration_ns))
    out.append("Messages:          " + str(info.message_count))
    lines = [f"Topic: {t.name} | Type: {t.type} | Count: {t.count} | "
             f"Serialization Format: {t.serialization_format}" for t in info.topics]
    out.append("Topic information: " + (lines[0] if lines else ""))
    out += [pad + line for line in lines[1:]]
    out.append(f"Service:           {info.services}")
    text = "\n".join(out) + "\nService information: "
    if info.note:
        text += "\n" + info.note
    return text


# ------------------------------------------------------------------------------------ the run
def _scenario_from_recording(bag: Bag, text: str, base_dir: Path | str | None):
    from cpf_sim.scenario import scenario_from_dict

    data = yaml.safe_load(text)
    if not isinstance(data, dict):
        raise RecordingError(f"{bag.path}: {SCENARIO_TOPIC} does not hold a scenario mapping")
    if base_dir is None:
        candidates = [bag.custom_data.get("cpf.base_dir")]
        if bag.directory is not None:
            candidates += [bag.directory.parent]
        base_dir = next((Path(c) for c in candidates if c and Path(c).is_dir()), Path.cwd())
    return scenario_from_dict(data, f"{bag.path} ({SCENARIO_TOPIC})", Path(base_dir))


def _rebuild(path, base_dir=None):
    """(series, meta, scenario) of a recording; raises IncompleteRecording when the recording
    does not hold every status of the run."""
    from cpf_msgs_py.convert import msg_to_status, packet_from
    from cpf_sim.series import SeriesBuilder

    bag = open_bag(path)
    scenario_text = None
    first_step_ns = None
    last_ns = None
    control: list[tuple[int, bytes]] = []
    relay_stats = None
    by_topic: dict[str, list[bytes]] = defaultdict(list)
    for topic, type_name, t, data in bag.messages():
        last_ns = t
        if topic == SCENARIO_TOPIC:
            if scenario_text is None:
                scenario_text = decode(type_name or "std_msgs/msg/String", data).data
        elif topic == STEP_TOPIC:
            if first_step_ns is None:
                first_step_ns = t
        elif topic == CONTROL_TOPIC:
            control.append((t, data))
        elif topic == RELAY_STATS_TOPIC:
            relay_stats = (type_name, data)
        elif type_name in (STATUS_TYPE, PACKET_TYPE):
            by_topic[topic].append(data)

    trunc = f"; {bag.note}" if bag.truncated else ""
    if scenario_text is None:
        raise IncompleteRecording(f"{bag.path}: the recording holds no {SCENARIO_TOPIC} message, "
                                  f"so the run cannot be rebuilt from it{trunc}")
    scenario = _scenario_from_recording(bag, scenario_text, base_dir)
    names, dt, n_steps = scenario.names, scenario.dt, scenario.n_steps
    builder = SeriesBuilder(names, n_steps, dt)
    for i, name in enumerate(names):
        for data in by_topic.get(f"/{name}/status", ()):
            msg = decode(STATUS_TYPE, data)
            if msg.vehicle != i or (msg.name and msg.name != name):
                raise RecordingError(f"{bag.path}: /{name}/status carries a status of vehicle "
                                     f"{msg.vehicle} ({msg.name!r}); expected {i} ({name!r})")
            if not 0 <= msg.step < n_steps:
                raise RecordingError(f"{bag.path}: /{name}/status at step {msg.step}, outside "
                                     f"the run's steps 0..{n_steps - 1}")
            builder.add_status(msg_to_status(msg, dt))
        for data in by_topic.get(f"/{name}/packets", ()):
            msg = decode(PACKET_TYPE, data)
            packet = packet_from(msg, i, dt)     # the relay's rule: it forwarded only these
            if packet is not None and 0 <= msg.step < n_steps:
                builder.add_packet(msg.step, packet)
    if relay_stats is not None:
        builder.lost = int(decode(relay_stats[0] or "cpf_msgs/msg/RelayStats",
                                  relay_stats[1]).lost)

    final = None
    for t, data in control:
        msg = decode("cpf_msgs/msg/RunControl", data)
        if msg.state != 0:
            final = (t, msg)
            break
    if final is None and control:
        final = (control[-1][0], decode("cpf_msgs/msg/RunControl", control[-1][1]))
    state = RUN_STATES.get(final[1].state, str(final[1].state)) if final else None
    aborted = state == "ABORTED"
    reason = final[1].reason if final else ""
    done_ns = final[0] if state == "DONE" else None
    if first_step_ns is not None and done_ns is not None:
        wall_s = (done_ns - first_step_ns) / 1e9
    elif first_step_ns is not None and last_ns is not None:
        wall_s = (last_ns - first_step_ns) / 1e9    # no DONE recorded: up to the last message
    else:
        wall_s = None
    meta = {
        "scenario": scenario.data,
        "scenario_name": scenario.name,
        "wall_s": wall_s,
        "state": state,
        "done": state == "DONE",
        "aborted": aborted,
        "reason": reason,
        "last_step": int(final[1].last_step) if final else None,
        "messages": bag.message_count,
        "truncated": bag.truncated,
        "note": bag.note,
    }
    try:
        series = builder.finish()
    except ValueError as exc:
        why = []
        if aborted:
            why.append(f"the run was aborted after step {meta['last_step']}: {reason}")
        elif state is None:
            why.append(f"it holds no {CONTROL_TOPIC} message (the run did not end normally)")
        elif state == "RUNNING":
            why.append("the run never reached DONE")
        raise IncompleteRecording(f"{bag.path}: {exc}" + "".join(f"; {w}" for w in why)
                                  + trunc) from None
    return series, meta, scenario


def series_from_bag(path: Path | str | Bag, base_dir: Path | str | None = None
                    ) -> tuple[Any, dict]:
    """Rebuild the run's `RunSeries` from a recording alone.

    The scenario comes from `/cpf/scenario` (dt, names, steps; `base_dir` resolves files the
    scenario names, default: the recorder's `cpf.base_dir`, else the run folder); every
    `/<vehicle>/status` gives one sample (t = step * dt exactly), every `/<vehicle>/packets`
    message one packet, the last `/relay/stats` the lost count.

    Returns (series, meta): meta holds `scenario` (the scenario mapping), `wall_s` (log time of
    RunControl DONE minus that of the first /cpf/step, s), `state`, `aborted`, `reason`,
    `last_step`, `truncated`, `note`. Raises IncompleteRecording naming the first missing
    status when the recording does not hold the whole run.
    """
    series, meta, _ = _rebuild(path, base_dir)
    return series, meta


def analyze_recording(path: Path | str | Bag, out_dir: Path | str,
                      base_dir: Path | str | None = None) -> dict:
    """summary.json, series.npz and the figures of a recorded (distributed) run into `out_dir`,
    from the recording alone; returns the summary. The distributed run and `cpf bag plot` both
    call this, so they write identical summary.json."""
    from cpf_sim.rundir import write_run_folder

    series, meta, scenario = _rebuild(path, base_dir)
    if meta["wall_s"] is None:
        raise IncompleteRecording(f"{open_bag(path).path}: no {STEP_TOPIC} message, so the run's "
                                  f"wall time is unknown")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    return write_run_folder(out, scenario, series, "distributed", meta["wall_s"])
