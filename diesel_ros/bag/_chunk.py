"""The open MCAP chunk, packed and closed by hand: the bytes ``mcap.Writer`` would write.

Why: a lockstep recording closes a chunk every few samples (the kill-safe fraction of
:class:`~diesel_ros.bag.writer.BagWriter`), and ``mcap``'s own close builds a record
object per chunk and writes each message-index entry with two calls (about 25 us a close
on this machine, some 700 closes in 3 000 samples); its ``add_message`` builds a
``Message`` per call. Here a message is one ``struct`` pack into the chunk's buffer and
two integers on its channel's index list, and a close is one pack per record and one
``write``. The file is byte for byte what ``add_message`` and ``flush`` give
(test/bag/test_bag_writer_fast.py), and the ``mcap`` writer still owns everything
outside the chunks (header, schemas, channels, metadata, summary): :class:`PackedChunk`
fills in its chunk indexes and statistics so that its ``finish`` writes the same summary.

It reads the ``mcap`` writer's private state (name-mangled attributes, checked at
start-up by :func:`packed_chunk`); an ``mcap`` whose internals differ gets ``None`` and
the writer falls back to ``add_message``.
"""

from __future__ import annotations

import io
import struct
import zlib
from collections.abc import Callable
from typing import Any, BinaryIO

from mcap.records import ChunkIndex
from mcap.writer import CompressionType, IndexType
from mcap.writer import Writer as McapWriter

__all__ = ["PackedChunk", "packed_chunk"]

#: A Message record's opcode, length, channel, sequence, log and publish times (MCAP spec).
_MESSAGE = struct.Struct("<BQHIQQ")
_MESSAGE_OPCODE = 0x05
_MESSAGE_FIELDS = 22  # record bytes before the payload, after opcode and length
#: A Chunk record up to its compression name: opcode, length, start, end, size, CRC, name.
_CHUNK_HEAD = struct.Struct("<BQQQQII")
_CHUNK_OPCODE = 0x06
_CHUNK_FIELDS = 8 + 8 + 8 + 4 + 4 + 8  # fixed bytes after opcode and length
_U64 = struct.Struct("<Q")
#: A MessageIndex record's opcode, length, channel and byte length of its entries.
_INDEX_HEAD = struct.Struct("<BQHI")
_INDEX_OPCODE = 0x07


def _compressor(compression: CompressionType) -> tuple[str, Callable[[bytes], bytes]]:
    """The chunk's compression name and function, as ``mcap.Writer`` names and applies it."""
    if compression == CompressionType.ZSTD:
        import zstandard  # one compressor for every chunk: the same frame, no set-up per close

        return "zstd", zstandard.ZstdCompressor(level=3).compress
    if compression == CompressionType.LZ4:
        import lz4.frame

        return "lz4", lz4.frame.compress
    return "", bytes


class PackedChunk:
    """The open chunk of an ``mcap`` writer: :meth:`add` a message, :meth:`close` the chunk.

    Built by :func:`packed_chunk`. ``stream`` is the file the writer writes to.
    """

    def __init__(self, stream: BinaryIO, compression: CompressionType,
                 internals: tuple[Any, Any, list[ChunkIndex], Callable[[], None]]) -> None:
        self._stream = stream
        self._builder, self._stats, self._chunk_indexes, self._flush_records = internals
        self._name, self._compress = _compressor(compression)
        self._name_bytes = self._name.encode()
        self._buffer: io.BytesIO = self._builder.record_writer._buffer
        self._index: dict[int, list[int]] = {}  # channel -> flat (log time, offset) pairs
        self._offset = 0
        self._start = 0
        self._end = 0
        self.messages = 0  #: messages in the open chunk

    def add(self, cid: int, log_time_ns: int, data: bytes, sequence: int) -> None:
        """Append one message record (the hot path: one pack, one write, one index entry)."""
        if not self.messages:
            # Schema and channel records registered since the last close are in the buffer.
            self._offset = self._buffer.tell()
            self._start = self._end = log_time_ns
        elif log_time_ns < self._start:
            self._start = log_time_ns
        elif log_time_ns > self._end:
            self._end = log_time_ns
        size = len(data)
        self._buffer.write(_MESSAGE.pack(_MESSAGE_OPCODE, _MESSAGE_FIELDS + size, cid, sequence,
                                         log_time_ns, log_time_ns) + data)
        index = self._index.get(cid)
        if index is None:
            self._index[cid] = [log_time_ns, self._offset]
        else:
            index += (log_time_ns, self._offset)
        self._offset += 31 + size
        self.messages += 1

    def close(self) -> None:
        """Write the chunk and its message indexes to ``stream`` (nothing if it is empty)."""
        if not self.messages:
            return
        self._flush_records()  # whatever the mcap writer holds outside chunks goes first
        data = self._builder.end()  # also gives the builder a fresh buffer
        self._buffer = self._builder.record_writer._buffer
        compressed = self._compress(data)
        start, end = self._start, self._end
        name = self._name_bytes
        head = _CHUNK_HEAD.pack(_CHUNK_OPCODE, _CHUNK_FIELDS + len(name) + len(compressed),
                                start, end, len(data), zlib.crc32(data), len(name))
        parts = [head, name, _U64.pack(len(compressed)), compressed]
        chunk_length = len(head) + len(name) + 8 + len(compressed)
        chunk_offset = self._stream.tell()
        index_offset = chunk_offset + chunk_length
        offsets: dict[int, int] = {}
        written = 0
        stats = self._stats
        counts = stats.channel_message_counts
        for cid, flat in self._index.items():
            offsets[cid] = index_offset + written
            entries = struct.pack(f"<{len(flat)}Q", *flat)
            parts.append(_INDEX_HEAD.pack(_INDEX_OPCODE, 6 + len(entries), cid, len(entries)))
            parts.append(entries)
            written += 15 + len(entries)
            counts[cid] += len(flat) // 2
        self._stream.write(b"".join(parts))
        self._chunk_indexes.append(ChunkIndex(
            message_start_time=start, message_end_time=end, chunk_start_offset=chunk_offset,
            chunk_length=chunk_length, message_index_offsets=offsets,
            message_index_length=written, compression=self._name,
            compressed_size=len(compressed), uncompressed_size=len(data)))
        if stats.message_count == 0 or start < stats.message_start_time:
            stats.message_start_time = start
        if end > stats.message_end_time:
            stats.message_end_time = end
        stats.message_count += self.messages
        stats.chunk_count += 1
        self._index = {}
        self.messages = 0


def packed_chunk(mcap: McapWriter, stream: BinaryIO,
                 compression: CompressionType) -> PackedChunk | None:
    """A :class:`PackedChunk` over ``mcap``'s internals, or None where they are not as expected.

    Expected: the chunk builder, statistics and chunk-index list of ``mcap`` 1.x, every
    index kind on, and no data-section CRC (this class writes to ``stream`` past the
    writer, which would then miss bytes in that CRC).
    """
    def private(name: str) -> Any:
        return getattr(mcap, f"_Writer__{name}", None)

    builder, stats, indexes = private("chunk_builder"), private("statistics"), private(
        "chunk_indices")
    flush = private("flush")
    if (builder is None or stats is None or not isinstance(indexes, list) or flush is None
            or private("enable_data_crcs") is not False or private("enable_crcs") is not True
            or private("index_types") != IndexType.ALL
            or not isinstance(getattr(getattr(builder, "record_writer", None), "_buffer", None),
                              io.BytesIO)
            or getattr(builder, "num_messages", None) != 0):
        return None
    return PackedChunk(stream, compression, (builder, stats, indexes, flush))
