"""Recordings: rosbag2-layout MCAP bags, written by the recorder node, read by everything else.

The layout is what `ros2 bag record -s mcap` writes on Jazzy: `<bag>/metadata.yaml`
(rosbag2_bagfile_information, version 9) and `<bag>/<bag name>_0.mcap` (profile "ros2",
schemas "ros2msg", messages "cdr"). Modules, by job: `qos`, `writer` (BagWriter), `reader`
(open_bag; truncated files too), `info` (`ros2 bag info`), `rebuild` (the run from its
recording). This module holds what they share: the layout's constants and the errors.
"""
from __future__ import annotations

__all__ = ["RecordingError", "NotARecording", "IncompleteRecording", "METADATA_FILE",
           "STORAGE_ID"]

METADATA_FILE = "metadata.yaml"
STORAGE_ID = "mcap"


class RecordingError(ValueError):
    """A recording cannot be read or does not hold what is asked of it."""


class NotARecording(RecordingError):
    """The path is not a recording (no bag directory, no readable .mcap)."""


class IncompleteRecording(RecordingError):
    """The recording does not hold the whole run (no scenario, a missing status, ...)."""
