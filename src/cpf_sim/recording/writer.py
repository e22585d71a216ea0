"""BagWriter: one rosbag2-layout bag directory, as the recorder node writes it.

* Every channel carries the metadata rosbag2_storage_mcap writes: `offered_qos_profiles`
  (see `qos`) and `topic_type_hash` (RIHS01).
* log_time = receive time (ns since the epoch, system clock), publish_time = the publisher's
  source timestamp when the middleware reports it.
* The writer closes a chunk at least every `flush()` (the recorder calls it twice a second),
  so a killed recorder leaves every message up to its last flush readable (see `reader`).
* The MCAP file itself is `mcap_file.McapFile`: the `mcap` package's layout and records, with
  a faster path for messages.
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Mapping

import yaml
from mcap.well_known import Profile

from cpf_msgs_py import schema

from . import METADATA_FILE, STORAGE_ID
from .mcap_file import McapFile
from .qos import parse_offered_qos

__all__ = ["BagWriter", "METADATA_VERSION", "ROS_DISTRO"]

METADATA_VERSION = 9
ROS_DISTRO = "jazzy"
LIBRARY = "cpf recorder (mcap python records)"


def _refuse_existing_recording(directory: Path) -> None:
    """FileExistsError when `directory` is a file or already holds a recording."""
    if not directory.exists():
        return
    if not directory.is_dir():
        raise FileExistsError(f"cannot record into {directory}: it is a file")
    clash = [p.name for p in directory.iterdir()
             if p.name == METADATA_FILE or p.suffix == ".mcap"]
    if clash:
        raise FileExistsError(f"cannot record into {directory}: it already holds "
                              f"a recording ({', '.join(sorted(clash))})")


class BagWriter:
    """Writes one rosbag2-layout bag directory: `<dir>/<dir name>_0.mcap` + `metadata.yaml`.

        w = BagWriter("run/recording")
        cid = w.add_topic("/cpf/step", "cpf_msgs/msg/Step", offered_qos_yaml(infos))
        w.write(cid, cdr_bytes, log_time_ns, publish_time_ns)
        w.close()

    `write` is the hot path (under a microsecond): it appends to the current chunk; a chunk is
    written out when it reaches `chunk_size` bytes or at the next `flush()`. `close()` writes
    the MCAP summary (statistics, indexes) and metadata.yaml; it is idempotent.
    """

    def __init__(self, directory: Path | str, *, chunk_size: int = 256 * 1024,
                 custom_data: Mapping[str, str] | None = None, ros_distro: str = ROS_DISTRO):
        self.directory = Path(directory)
        _refuse_existing_recording(self.directory)
        self.directory.mkdir(parents=True, exist_ok=True)
        self.file_name = f"{self.directory.name}_0.mcap"
        self.path = self.directory / self.file_name
        self.custom_data = {str(k): str(v) for k, v in (custom_data or {}).items()}
        self.ros_distro = ros_distro
        self._stream = open(self.path, "wb")
        self._mcap = McapFile(self._stream, chunk_size=chunk_size, profile=Profile.ROS2,
                              library=LIBRARY)
        self._stream.flush()
        self._schemas: dict[str, int] = {}
        self.topics: list[dict] = []            # per channel id - 1: name, type, qos, hash
        self.closed = False

    @property
    def counts(self) -> list[int]:
        """Messages per channel id - 1, in the chunks written (all of them once closed)."""
        return self._mcap.counts

    @property
    def message_count(self) -> int:
        """Messages written so far."""
        return self._mcap.message_count

    # -- setup -------------------------------------------------------------------------------
    def _schema_id(self, type_name: str) -> int:
        """The MCAP schema of `type_name` (registered once); 0 when its definition is not
        installed (readers then see raw CDR only)."""
        if type_name not in self._schemas:
            try:
                text = schema.ros2msg_schema(type_name)
                self._schemas[type_name] = self._mcap.add_schema(
                    name=type_name, encoding="ros2msg", data=text.encode())
            except schema.MessageDefinitionNotFound:
                self._schemas[type_name] = 0
        return self._schemas[type_name]

    def add_topic(self, name: str, type_name: str, offered_qos_yaml: str = "",
                  type_description_hash: str | None = None) -> int:
        """Register a topic (one MCAP channel); returns its channel id (1, 2, ...).
        `type_description_hash`: RIHS01 (default: computed from the installed definition, ''
        when there is none)."""
        if any(t["name"] == name for t in self.topics):
            raise ValueError(f"topic {name} is already registered")
        schema_id = self._schema_id(type_name)
        type_hash = type_description_hash
        if type_hash is None:
            try:
                type_hash = schema.type_description_hash(type_name)
            except schema.MessageDefinitionNotFound:
                type_hash = ""
        cid = self._mcap.add_channel(
            topic=name, message_encoding="cdr", schema_id=schema_id,
            metadata={"offered_qos_profiles": offered_qos_yaml, "topic_type_hash": type_hash})
        if cid != len(self.topics) + 1:
            raise RuntimeError(f"unexpected MCAP channel id {cid}")
        self.topics.append({"name": name, "type": type_name, "qos": offered_qos_yaml,
                            "hash": type_hash})
        return cid

    # -- hot path ----------------------------------------------------------------------------
    def write(self, channel_id: int, data: bytes, log_time_ns: int,
              publish_time_ns: int | None = None) -> None:
        """Append one message (CDR bytes) to channel `channel_id`."""
        self._mcap.add_message(channel_id, log_time_ns, data,
                               log_time_ns if publish_time_ns is None else publish_time_ns)

    def flush(self) -> None:
        """Write the pending chunk and flush the file, so that everything so far survives a
        kill of the process."""
        if self.closed:
            return
        self._mcap.flush_chunk()
        self._stream.flush()

    # -- end ---------------------------------------------------------------------------------
    def metadata(self) -> dict:
        """The rosbag2_bagfile_information mapping (version 9) of what was written (the chunks
        written: `close` writes the last one first)."""
        start, last = self._mcap.time_range() or (0, 0)
        duration = last - start
        return {
            "version": METADATA_VERSION,
            "storage_identifier": STORAGE_ID,
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": sum(self.counts),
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
                       "message_count": sum(self.counts)}],
            "custom_data": dict(self.custom_data) or None,
            "ros_distro": self.ros_distro,
        }

    def close(self) -> None:
        """Write the MCAP summary and metadata.yaml (atomically); idempotent."""
        if self.closed:
            return
        self.closed = True
        self._mcap.flush_chunk()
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
