"""What `ros2 bag info` says about a recording: `bag_info` (the facts), `format_bag_info`.

Counts and times are taken from the MCAP file(s) themselves, not from metadata.yaml, so that a
truncated recording is described as far as it can be read (`BagInfo.note` says so, and
`metadata_message_count` what metadata.yaml claimed). ROS-free.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from . import STORAGE_ID
from .qos import parse_offered_qos
from .reader import Bag, format_duration, format_time_point, open_bag

__all__ = ["TopicInfo", "BagInfo", "bag_info", "format_bag_info"]


@dataclass
class TopicInfo:
    """One recorded topic: its type, message count and the QoS its publishers offered."""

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


def _files_and_size(bag: Bag) -> tuple[list[str], int]:
    """The bag's file names (as metadata.yaml lists them) and its size in bytes."""
    if bag.directory is None:
        return [str(bag.path)], bag.files[0].size
    size = sum(p.stat().st_size for p in bag.directory.iterdir() if p.is_file())
    names = [f.path.name for f in bag.files]
    if bag.metadata is not None:
        names = list(bag.metadata.get("relative_file_paths") or names)
    return names, size


def _topic_infos(bag: Bag) -> list[TopicInfo]:
    """Every channel's topic, by name; type, QoS and hash from the .mcap, else metadata.yaml."""
    listed = {t["topic_metadata"]["name"]: t["topic_metadata"]
              for t in (bag.metadata or {}).get("topics_with_message_count", [])}
    per_topic: dict[str, TopicInfo] = {}
    for f in bag.files:
        for cid, ch in f.channels.items():
            ti = per_topic.get(ch.topic)
            if ti is None:
                qos = parse_offered_qos(ch.metadata.get("offered_qos_profiles"))
                tm = listed.get(ch.topic, {})
                if not qos and tm:
                    qos = parse_offered_qos(tm.get("offered_qos_profiles"))
                ti = per_topic[ch.topic] = TopicInfo(
                    ch.topic, f.type_of(ch) or tm.get("type", ""), 0, ch.message_encoding, qos,
                    ch.metadata.get("topic_type_hash") or tm.get("type_description_hash", ""))
            ti.count += f.counts.get(cid, 0)
    return sorted(per_topic.values(), key=lambda t: t.name)


def _ros_distro(bag: Bag) -> str:
    """metadata.yaml's ros_distro, else the one recorded inside the .mcap, else 'unknown'."""
    inside = (f.metadata_records.get("rosbag2", {}).get("ROS_DISTRO") for f in bag.files)
    return ((bag.metadata or {}).get("ros_distro")
            or next((d for d in inside if d), "") or "unknown")


def bag_info(path: Path | str | Bag) -> BagInfo:
    """The facts `ros2 bag info` prints about a recording (see `open_bag` for `path`)."""
    bag = open_bag(path)
    files, size = _files_and_size(bag)
    meta = bag.metadata or {}
    return BagInfo(
        path=bag.path, files=files, bag_size=size,
        storage_id=meta.get("storage_identifier") or STORAGE_ID, ros_distro=_ros_distro(bag),
        start_ns=bag.start_ns, end_ns=bag.end_ns, message_count=bag.message_count,
        topics=_topic_infos(bag), truncated=bag.truncated, note=bag.note,
        metadata_message_count=meta.get("message_count"))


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
    out.append("Duration:          " + format_duration(info.duration_ns) + "s")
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
