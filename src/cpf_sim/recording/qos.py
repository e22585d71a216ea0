"""The publishers' QoS as rosbag2 stores it with a recording (metadata version 9).

Every MCAP channel carries `offered_qos_profiles`: the YAML text of a list of profiles,
policies as strings ('reliable', 'keep_all'), durations as {sec, nsec}. In metadata.yaml the
same list is a YAML *sequence*, not a string: Jazzy's rosbag2 refuses a string there.
ROS-free: an rclpy QoSProfile is read through its attributes, never imported.
"""
from __future__ import annotations

from typing import Any, Iterable, Mapping

import yaml

__all__ = ["qos_to_dict", "offered_qos_yaml", "parse_offered_qos"]

_NS = 1_000_000_000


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
