"""BagWriter: a rosbag2 directory (metadata.yaml + one MCAP file) written with ``mcap``.

The writer owns the chunking instead of leaving it to ``mcap``: a chunk closes when it
reaches ``chunk_size`` bytes, spans ``chunk_interval_ns`` of log time, or holds more
than ``max_open_fraction`` of all the messages written so far, and every closed chunk is
pushed to the operating system at once. A recorder killed with SIGKILL therefore leaves a
file whose complete chunks are all on disk, and ``recover`` reads them back: at least
99.5 % of the messages written (the default fraction, 0.005), however early the kill.
The fraction rule makes the first chunks tiny (the first 200 messages are one chunk
each) and lets them grow with the recording, so a long bag still has few chunks (about
200 ln(N/200) + 200 for N messages, until the size and interval caps take over): 15 001
samples of 7 topics take 22 % more disk than with 10 s chunks.
Messages arrive already serialized (CDR) and are stored as they are: :meth:`BagWriter.write`
packs each one into the open chunk itself and closes chunks itself (:mod:`._chunk`), with
the same records, indexes and statistics ``mcap.Writer.add_message`` and ``flush`` write
(the file is byte for byte the same, test/bag/test_bag_writer_fast.py); with an ``mcap``
whose internals differ it falls back to ``add_message``.
"""

from __future__ import annotations

import os
import statistics
from pathlib import Path
from types import TracebackType
from typing import BinaryIO

from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter

from .. import __version__
from . import metadata as md
from ._chunk import packed_chunk
from .errors import WriterError
from .msgtypes import MessageType, message_type
from .qos import SAMPLE_QOS_YAML

_COMPRESSION = {
    "zstd": CompressionType.ZSTD,
    "lz4": CompressionType.LZ4,
    "none": CompressionType.NONE,
}
#: Bytes one message adds to a chunk besides its payload (record header and fields).
_MESSAGE_OVERHEAD = 31
#: Log-time steps looked at to infer the sample time when none is given.
_STEPS_FOR_SAMPLE_TIME = 1024


class BagWriter:
    """Write a rosbag2 MCAP bag directory; use as a context manager or call :meth:`close`.

    Args:
        path: The bag directory; it must not exist yet (or be empty).
        compression: Chunk compression, ``"zstd"``, ``"lz4"`` or ``"none"``.
        chunk_size: Uncompressed bytes after which a chunk closes.
        chunk_interval_ns: Log-time span after which a chunk closes (0: by size only).
        sample_time_ns: The sample time Ts to store in custom_data; ``None`` infers it
            at close from the median step between consecutive log times of a topic.
        custom_data: Extra ``custom_data`` entries (strings).
        fsync: Also fsync each closed chunk (survives power loss, not only SIGKILL).
        file_name: Name of the MCAP file; default ``NAME_0.mcap`` for directory ``NAME``
            as rosbag2 names it (``recover`` passes the original name).
        max_open_fraction: The open chunk (what a SIGKILL loses) never holds more than
            this fraction of the messages written; ``None`` closes chunks by size and
            interval only (``recover`` rewriting a bag that is already safe on disk).
        min_open_messages: The open chunk may always hold this many messages, whatever
            the fraction: early in a recording the fraction alone closes a chunk every
            message or two (each close compresses and writes), and a floor of one
            sample's 7 messages cuts the closes of a 3 000-sample run by a third
            (1 045 to 703). A SIGKILL then loses at most
            ``max(max_open_fraction * written, min_open_messages)`` messages.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        compression: str = "zstd",
        chunk_size: int = 1 << 20,
        chunk_interval_ns: int = 10_000_000_000,
        sample_time_ns: int | None = None,
        custom_data: dict[str, str] | None = None,
        fsync: bool = False,
        file_name: str | None = None,
        max_open_fraction: float | None = 0.005,
        min_open_messages: int = 0,
    ) -> None:
        if compression not in _COMPRESSION:
            raise WriterError(
                f"compression must be one of {sorted(_COMPRESSION)}, got {compression!r}"
            )
        if chunk_size < 1 or chunk_interval_ns < 0:
            raise WriterError("chunk_size must be positive and chunk_interval_ns not negative")
        if max_open_fraction is not None and not 0.0 <= max_open_fraction <= 1.0:
            raise WriterError(f"max_open_fraction must be in [0, 1] or None, got "
                              f"{max_open_fraction!r}")
        if min_open_messages < 0:
            raise WriterError(f"min_open_messages must not be negative, got {min_open_messages}")
        self._max_open = max_open_fraction
        self._min_open = min_open_messages
        self.path = Path(path)
        self.file_name = file_name or f"{self.path.name}_0.mcap"
        self._chunk_size = chunk_size
        self._chunk_interval = chunk_interval_ns or 2**63
        self._fsync = fsync
        self._custom: dict[str, str] = dict(custom_data or {})
        self._sample_time_ns = sample_time_ns
        if sample_time_ns is not None:
            self._custom[md.SAMPLE_TIME_KEY] = str(int(sample_time_ns))
        self._stream = self._create()
        self._mcap = McapWriter(
            self._stream,
            chunk_size=2**62,  # chunks are closed by _close_chunk only
            compression=_COMPRESSION[compression],
        )
        self._mcap.start(profile="ros2", library=f"diesel_ros/{__version__}")
        self._chunk = packed_chunk(self._mcap, self._stream, _COMPRESSION[compression])
        #: Whether chunks are packed by hand (:mod:`._chunk`); set False before the first
        #: write for ``mcap``'s own ``add_message`` (the tests compare the two files).
        self.packed = self._chunk is not None
        if self._custom:
            # Written now, outside any chunk, so that recover() still finds it after a kill.
            self._mcap.add_metadata("diesel_ros", dict(self._custom))
        self._mcap.flush()
        self._schemas: dict[str, int] = {}
        self._topics: dict[int, md.TopicEntry] = {}
        self._ids_by_topic: dict[str, int] = {}
        self._counts: dict[int, int] = {}
        self._start_ns = 2**63
        self._end_ns = 0
        self._chunk_messages = 0
        self._chunk_bytes = 0
        self._chunk_start = 0
        self._written = 0
        self._last_time: dict[int, int] = {}
        self._steps: list[int] = []
        self._closed = False

    def _create(self) -> BinaryIO:
        try:
            self.path.mkdir(parents=True, exist_ok=True)
            if any(self.path.iterdir()):
                raise WriterError(f"bag directory {self.path} already exists and is not empty")
            # Kept open for the writer's life and closed in close().
            return open(self.path / self.file_name, "xb")
        except OSError as exc:
            raise WriterError(f"cannot create bag {self.path}: {exc}") from exc

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        # Close even on error: what was written so far is worth a readable bag.
        self.close()

    @property
    def message_count(self) -> int:
        """Messages written so far."""
        return sum(self._counts.values())

    def set_custom_data(self, key: str, value: str) -> None:
        """Add or replace a ``custom_data`` entry written at close (e.g. loss counts)."""
        self._custom[key] = str(value)

    def add_connection(
        self,
        topic: str,
        msgtype: str,
        qos_yaml: str = SAMPLE_QOS_YAML,
        *,
        definition: MessageType | None = None,
    ) -> int:
        """Register a topic and return its connection id for :meth:`write`.

        ``qos_yaml`` is the offered QoS as rosbag2 stores it (see :mod:`.qos`);
        ``definition`` overrides the type registry (``recover`` passes the file's schema).
        Registering the same topic and type again returns the same id.
        """
        self._check_open()
        known = self._ids_by_topic.get(topic)
        if known is not None:
            if self._topics[known].msgtype != msgtype:
                raise WriterError(
                    f"topic {topic} is already in the bag as {self._topics[known].msgtype}, "
                    f"not {msgtype}"
                )
            return known
        mtype = definition or message_type(msgtype)
        schema_id = self._schemas.get(msgtype)
        if schema_id is None:
            schema_id = self._mcap.register_schema(
                msgtype, "ros2msg", mtype.definition.encode("utf-8")
            )
            self._schemas[msgtype] = schema_id
        cid = self._mcap.register_channel(
            topic,
            "cdr",
            schema_id,
            {"offered_qos_profiles": qos_yaml, "topic_type_hash": mtype.type_hash},
        )
        self._topics[cid] = md.TopicEntry(topic, msgtype, mtype.type_hash, qos_yaml, 0)
        self._ids_by_topic[topic] = cid
        self._counts[cid] = 0
        return cid

    def type_hash(self, connection_id: int) -> str:
        """The RIHS01 hash the bag stores for a connection (to compare with live publishers)."""
        return self._topics[connection_id].type_hash

    def write(self, connection_id: int, log_time_ns: int, raw_cdr: bytes) -> None:
        """Append one serialized message logged at ``log_time_ns`` (the hot path).

        Written for the interpreter: locals and plain comparisons, no ``min``/``max``
        calls, the open chunk's bookkeeping in :class:`._chunk.PackedChunk`.
        """
        counts = self._counts
        sequence = counts.get(connection_id, -1) + 1
        if not sequence:
            raise WriterError(f"unknown connection id {connection_id}")
        if self._closed:
            raise WriterError(f"bag {self.path} is already closed")
        open_messages = self._chunk_messages
        if open_messages and (
            self._chunk_bytes >= self._chunk_size
            or log_time_ns - self._chunk_start >= self._chunk_interval
        ):
            self._close_chunk()
            open_messages = 0
        if not open_messages:
            self._chunk_start = log_time_ns
        chunk = self._chunk
        if chunk is not None and self.packed:
            chunk.add(connection_id, log_time_ns, raw_cdr, sequence)
        else:
            self._mcap.add_message(connection_id, log_time_ns, raw_cdr, log_time_ns, sequence)
        counts[connection_id] = sequence
        written = self._written = self._written + 1
        open_messages = self._chunk_messages = open_messages + 1
        self._chunk_bytes += len(raw_cdr) + _MESSAGE_OVERHEAD
        if log_time_ns < self._start_ns:
            self._start_ns = log_time_ns
        if log_time_ns > self._end_ns:
            self._end_ns = log_time_ns
        if self._sample_time_ns is None:
            self._note_step(connection_id, log_time_ns)
        if (open_messages > self._min_open and self._max_open is not None
                and open_messages > self._max_open * written):
            self._close_chunk()  # a kill now would lose more than the allowed fraction

    def _note_step(self, connection_id: int, log_time_ns: int) -> None:
        """Keep the first log-time steps of each topic, to infer the sample time from."""
        if len(self._steps) < _STEPS_FOR_SAMPLE_TIME:
            last = self._last_time.get(connection_id)
            if last is not None and log_time_ns > last:
                self._steps.append(log_time_ns - last)
            self._last_time[connection_id] = log_time_ns

    def _end_chunk(self) -> None:
        """Write the open chunk (packed by hand or by ``mcap``) and what precedes it."""
        if self.packed:
            assert self._chunk is not None
            self._chunk.close()
        self._mcap.flush()

    def _close_chunk(self) -> None:
        """Finish the open chunk and hand it to the OS so a SIGKILL cannot lose it."""
        try:
            self._end_chunk()
            if self._fsync:
                os.fsync(self._stream.fileno())
        except OSError as exc:
            raise WriterError(f"cannot write bag {self.path}: {exc}") from exc
        self._chunk_messages = 0
        self._chunk_bytes = 0

    def sample_time_ns(self) -> int | None:
        """The sample time the bag will record: given, else inferred from the log times."""
        if self._sample_time_ns is not None:
            return self._sample_time_ns
        return int(statistics.median(self._steps)) if self._steps else None

    def close(self) -> None:
        """Write the MCAP summary, the ``rosbag2`` metadata record and metadata.yaml."""
        if self._closed:
            return
        self._closed = True
        ts = self.sample_time_ns()
        if ts is not None:
            self._custom[md.SAMPLE_TIME_KEY] = str(ts)
        topics = [
            md.TopicEntry(t.name, t.msgtype, t.type_hash, t.qos_yaml, self._counts[cid])
            for cid, t in self._topics.items()
        ]
        info = md.build_metadata(
            self.file_name, topics, self._start_ns, self._end_ns, self._custom
        )
        try:
            self._end_chunk()
            self._mcap.add_metadata(
                "rosbag2",
                {"serialized_metadata": md.dump(info), "ros_distro": md.ros_distro()},
            )
            self._mcap.finish()
            self._stream.flush()
            if self._fsync:
                os.fsync(self._stream.fileno())
            self._stream.close()
            md.write_metadata_file(self.path, info)
        except OSError as exc:
            raise WriterError(f"cannot finish bag {self.path}: {exc}") from exc

    def _check_open(self) -> None:
        if self._closed:
            raise WriterError(f"bag {self.path} is already closed")
