"""McapFile: the MCAP file of a bag, laid out as the `mcap` package's Writer lays it out
(chunked, uncompressed; message indexes, chunk indexes, statistics and the summary section),
with a message appended to the open chunk by one pre-packed record header.

Why not the Writer itself: its `add_message` builds a Message record object, updates its
statistics and writes the record field by field, about 3 µs of Python per message; the
recorder writes every message of a run (`docs/design.md`, D38). Here a message costs one
`struct.pack`, two appends to the chunk and one to its channel's index (~0.3 µs); the indexes
and statistics are made once per chunk and at the end. Every record but the message and its
index is written by the `mcap` package's own record classes. As with the Writer, the schemas
and channels are written into the chunk open when they are registered, so a file cut short
still names the channel of every message before it (`reader`).
"""
from __future__ import annotations

import struct
import zlib
from array import array
from itertools import chain
from typing import BinaryIO

from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    McapRecord,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)
from mcap.writer import MCAP0_MAGIC

__all__ = ["McapFile"]

# a Message record's head: opcode, record length, channel id, sequence, log time, publish time
_MESSAGE = struct.Struct("<BQHIQQ")
_MESSAGE_FIELDS = _MESSAGE.size - 9         # the record length counts what follows its head
_OP_MESSAGE = int(Opcode.MESSAGE)
_INDEX_HEAD = struct.Struct("<BQHI")         # MessageIndex: opcode, length, channel, records


def _encoded(*records: McapRecord) -> bytes:
    builder = RecordBuilder()
    for record in records:
        record.write(builder)
    return builder.end()


class McapFile:
    """One MCAP file written to `stream` (a binary file, at its start)."""

    def __init__(self, stream: BinaryIO, *, chunk_size: int, profile: str, library: str):
        self._out, self.chunk_size = stream, chunk_size
        self._schemas: list[Schema] = []
        self._channels: list[Channel] = []
        self._chunk_indexes: list[ChunkIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self.counts: list[int] = []             # messages per channel id - 1, chunks written
        self.message_count = 0                  # messages added
        self._chunk = bytearray()
        self._index: dict[int, list[tuple[int, int]]] = {}   # channel: (log time, offset)
        stream.write(MCAP0_MAGIC + _encoded(Header(profile=profile, library=library)))

    def add_schema(self, name: str, encoding: str, data: bytes) -> int:
        schema = Schema(id=len(self._schemas) + 1, name=name, encoding=encoding, data=data)
        self._schemas.append(schema)
        self._chunk += _encoded(schema)
        return schema.id

    def add_channel(self, topic: str, message_encoding: str, schema_id: int,
                    metadata: dict[str, str]) -> int:
        channel = Channel(id=len(self._channels) + 1, topic=topic, schema_id=schema_id,
                          message_encoding=message_encoding, metadata=metadata)
        self._channels.append(channel)
        self.counts.append(0)
        self._chunk += _encoded(channel)
        return channel.id

    def add_message(self, channel_id: int, log_time: int, data: bytes,
                    publish_time: int) -> None:
        """The hot path: one message (its bytes as they are) into the open chunk."""
        chunk = self._chunk
        index = self._index.get(channel_id)
        if index is None:
            index = self._index[channel_id] = []
        index.append((log_time, len(chunk)))
        chunk += _MESSAGE.pack(_OP_MESSAGE, _MESSAGE_FIELDS + len(data), channel_id, 0,
                               log_time, publish_time)
        chunk += data
        self.message_count += 1
        if len(chunk) > self.chunk_size:
            self.flush_chunk()

    def flush_chunk(self) -> None:
        """Write the open chunk and its message indexes, if it holds a message."""
        if not self._index:
            return
        data = bytes(self._chunk)
        times = [t for records in self._index.values() for t, _ in records]
        start, end = min(times), max(times)
        offset = self._out.tell()
        chunk = _encoded(Chunk(message_start_time=start, message_end_time=end,
                               uncompressed_size=len(data), uncompressed_crc=zlib.crc32(data),
                               compression="", data=data))
        indexes, offsets = bytearray(), {}
        for channel_id, records in self._index.items():
            offsets[channel_id] = offset + len(chunk) + len(indexes)
            flat = array("Q", chain.from_iterable(records))
            indexes += _INDEX_HEAD.pack(int(Opcode.MESSAGE_INDEX), 6 + 8 * len(flat),
                                        channel_id, 8 * len(flat)) + flat.tobytes()
            self.counts[channel_id - 1] += len(records)
        self._out.write(chunk)
        self._out.write(indexes)
        self._chunk_indexes.append(ChunkIndex(
            message_start_time=start, message_end_time=end, chunk_start_offset=offset,
            chunk_length=len(chunk), message_index_offsets=offsets,
            message_index_length=len(indexes), compression="", compressed_size=len(data),
            uncompressed_size=len(data)))
        self._chunk, self._index = bytearray(), {}

    def time_range(self) -> tuple[int, int] | None:
        """(first, last) log time of the chunks written; None before the first."""
        if not self._chunk_indexes:
            return None
        return (min(c.message_start_time for c in self._chunk_indexes),
                max(c.message_end_time for c in self._chunk_indexes))

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        record = _encoded(Metadata(name=name, metadata=data))
        self._metadata_indexes.append(MetadataIndex(offset=self._out.tell(),
                                                    length=len(record), name=name))
        self._out.write(record)

    def finish(self) -> None:
        """The last chunk, the data end, the summary section and the footer."""
        self.flush_chunk()
        self._out.write(_encoded(DataEnd(data_section_crc=0)))
        summary_start = self._out.tell()
        first, last = self.time_range() or (0, 0)
        statistics = Statistics(
            message_count=self.message_count, schema_count=len(self._schemas),
            channel_count=len(self._channels), attachment_count=0,
            metadata_count=len(self._metadata_indexes), chunk_count=len(self._chunk_indexes),
            message_start_time=first, message_end_time=last,
            channel_message_counts={i: n for i, n in enumerate(self.counts, 1) if n})
        summary, offsets = bytearray(), []
        for opcode, group in ((Opcode.SCHEMA, self._schemas), (Opcode.CHANNEL, self._channels),
                              (Opcode.STATISTICS, [statistics]),
                              (Opcode.CHUNK_INDEX, self._chunk_indexes),
                              (Opcode.METADATA_INDEX, self._metadata_indexes)):
            offsets.append(SummaryOffset(group_opcode=opcode,
                                         group_start=summary_start + len(summary),
                                         group_length=len(records := _encoded(*group))))
            summary += records
        offsets_start = summary_start + len(summary)
        summary += _encoded(*offsets)
        # the footer's CRC covers the summary and the footer's fields before the CRC
        crc = zlib.crc32(struct.pack("<BQQQ", Opcode.FOOTER, 20, summary_start, offsets_start),
                         zlib.crc32(summary))
        self._out.write(bytes(summary) + _encoded(Footer(
            summary_start=summary_start, summary_offset_start=offsets_start, summary_crc=crc))
            + MCAP0_MAGIC)
