"""What the bag verbs share (ros2bag.api): the RUN_OR_BAG argument and opening a recording.

Every verb accepts the run folder, the recording folder or the .mcap file itself; a path that
is not a recording is a one-line error (VerbError), as is an unreadable file. A truncated
recording (a killed recorder, a cut file) is opened as far as it can be read.
"""
from __future__ import annotations

from cpf_sim.recording import RecordingError
from cpf_sim.recording.info import BagInfo, bag_info
from cpf_sim.recording.reader import Bag, open_bag

from .. import VerbError

__all__ = ["add_bag_argument", "open_recording", "recording_info", "truncation_note"]


def add_bag_argument(parser) -> None:
    parser.add_argument("bag_path", metavar="RUN_OR_BAG",
                        help="a run folder, its recording folder (metadata.yaml + .mcap) or "
                             "the .mcap file")


def open_recording(path: str) -> Bag:
    """`open_bag`, its errors as VerbError."""
    try:
        return open_bag(path)
    except RecordingError as e:
        raise VerbError(str(e)) from None
    except OSError as e:
        raise VerbError(f"cannot read recording {path}: {e}") from None


def recording_info(path: str) -> tuple[Bag, BagInfo]:
    """(bag, `bag_info` of it), errors as VerbError."""
    bag = open_recording(path)
    try:
        return bag, bag_info(bag)
    except RecordingError as e:
        raise VerbError(str(e)) from None


def truncation_note(bag: Bag) -> str | None:
    """The bag's 'truncated recording: ...' note, plus what metadata.yaml claimed."""
    if not bag.truncated:
        return None
    note = bag.note or "truncated recording"
    listed = (bag.metadata or {}).get("message_count")
    if listed is not None:
        note += f"; {listed} messages are listed in metadata.yaml"
    return note
