"""Rebuilding a bag whose recorder was killed: summary, footer and metadata.yaml.

A SIGKILL leaves the MCAP file without its summary and footer and the directory without
metadata.yaml, but every chunk the writer closed is complete on disk (BagWriter flushes
each one). ``recover`` walks the file record by record, keeps every record that is whole
and whose chunk checksum holds, stops at the first one that is not, and rewrites the
kept messages into a fresh bag in place of the old file. The rewrite goes to a sibling
folder first and replaces the damaged file only when it is complete.
"""

from __future__ import annotations

import io
import os
import shutil
import struct
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO

import yaml
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, McapRecord, Message, Metadata, Schema
from mcap.stream_reader import breakup_chunk

from .errors import BagError, CorruptBagError, ReaderError
from .metadata import METADATA_FILE, SAMPLE_TIME_KEY, custom_data_of
from .msgtypes import KNOWN_TYPES, MessageType
from .reader import MCAP_MAGIC
from .writer import BagWriter

_HEADER = struct.Struct("<BQ")


@dataclass
class RecoverReport:
    """What ``recover`` found: messages kept per topic and how the file ended."""

    path: Path
    file_name: str
    intact: bool = False
    chunks: int = 0
    messages_by_topic: dict[str, int] = field(default_factory=dict)
    skipped_messages: int = 0
    discarded_bytes: int = 0
    stop_reason: str = ""

    @property
    def messages(self) -> int:
        """Messages in the rebuilt bag."""
        return sum(self.messages_by_topic.values())

    def summary(self) -> str:
        """One paragraph for the command line."""
        state = "was intact" if self.intact else f"ended early ({self.stop_reason})"
        lines = [
            f"bag {self.path}: {self.file_name} {state}; rebuilt with {self.messages} messages "
            f"from {self.chunks} chunks"
        ]
        if self.discarded_bytes:
            lines.append(f"  discarded {self.discarded_bytes} bytes of incomplete data at the end")
        if self.skipped_messages:
            lines.append(f"  skipped {self.skipped_messages} messages of channels without a schema")
        lines += [f"  {topic}: {n}" for topic, n in sorted(self.messages_by_topic.items())]
        return "\n".join(lines)


def recover(path: str | os.PathLike[str]) -> RecoverReport:
    """Rebuild the summary and metadata.yaml of bag ``path`` from its complete records.

    Works on a bag whose recorder was killed or whose file was cut; an intact bag is
    rewritten unchanged. Raises :class:`ReaderError` when ``path`` holds no MCAP file and
    :class:`CorruptBagError` when the file is not MCAP at all.
    """
    directory = Path(path)
    source = _mcap_file(directory)
    report = RecoverReport(directory, source.name)
    tmp = directory.parent / f".{directory.name}.recovering"
    shutil.rmtree(tmp, ignore_errors=True)
    try:
        with source.open("rb") as stream:
            _rebuild(stream, source.stat().st_size, tmp, report)
        os.replace(tmp / source.name, source)
        os.replace(tmp / METADATA_FILE, directory / METADATA_FILE)
    except OSError as exc:
        raise ReaderError(f"cannot rebuild bag {directory}: {exc}") from exc
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return report


def bag_directories(path: str | os.PathLike[str]) -> list[Path]:
    """The bags at ``path``: itself when it is a bag, else every bag below it, sorted.

    A bag is a directory holding an ``.mcap`` file. A command that records several bags
    (``sweep``, ``compare``, ``demo``) keeps them in subdirectories of its output, so
    ``diesel-ros bag recover OUT`` after a kill finds them all. ReaderError when there is
    no bag at all.
    """
    root = Path(path)
    if not root.is_dir():
        raise ReaderError(f"bag {root} does not exist or is not a directory")
    if any(root.glob("*.mcap")):
        return [root]
    found = sorted({p.parent for p in root.rglob("*.mcap")
                    if not any(part.startswith(".") for part in p.relative_to(root).parts)})
    if not found:
        raise ReaderError(f"no bag in {root}: neither it nor a directory below it holds an "
                          ".mcap file")
    return found


def _mcap_file(directory: Path) -> Path:
    if not directory.is_dir():
        raise ReaderError(f"bag {directory} does not exist or is not a directory")
    files = sorted(directory.glob("*.mcap"))
    preferred = directory / f"{directory.name}_0.mcap"
    if preferred in files:
        return preferred
    if len(files) != 1:
        raise ReaderError(
            f"bag {directory}: expected one .mcap file, found {len(files)}"
            + (f" ({', '.join(f.name for f in files)})" if files else "")
        )
    return files[0]


class _Rebuild:
    """Feeds the records of the damaged file into a new BagWriter, created at first chunk."""

    def __init__(self, target: Path, report: RecoverReport) -> None:
        self.target = target
        self.report = report
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, int] = {}  # old channel id -> new connection id
        self.topics: dict[int, str] = {}
        self.custom: dict[str, str] = {}
        self.writer: BagWriter | None = None

    def writer_for(self, compression: str) -> BagWriter:
        if self.writer is None:
            stored = self.custom.get(SAMPLE_TIME_KEY, "")
            self.writer = BagWriter(
                self.target,
                compression=compression if compression in ("zstd", "lz4") else "none",
                sample_time_ns=int(stored) if stored.isdigit() else None,
                custom_data={k: v for k, v in self.custom.items() if k != SAMPLE_TIME_KEY},
                file_name=self.report.file_name,
                max_open_fraction=None,  # a rewrite, replacing the file only when complete
            )
        return self.writer

    def add(self, record: object, compression: str = "zstd") -> None:
        if isinstance(record, Schema):
            self.schemas[record.id] = record
        elif isinstance(record, Channel):
            self.add_channel(record, self.writer_for(compression))
        elif isinstance(record, Message):
            cid = self.channels.get(record.channel_id)
            if cid is None:
                self.report.skipped_messages += 1
                return
            self.writer_for(compression).write(cid, record.log_time, record.data)
            topic = self.topics[record.channel_id]
            self.report.messages_by_topic[topic] = self.report.messages_by_topic.get(topic, 0) + 1
        elif isinstance(record, Metadata):
            self.add_metadata(record)

    def add_channel(self, channel: Channel, writer: BagWriter) -> None:
        schema = self.schemas.get(channel.schema_id)
        if schema is None or channel.id in self.channels:
            return
        type_hash = channel.metadata.get("topic_type_hash", "")
        if not type_hash and schema.name in KNOWN_TYPES:
            type_hash = KNOWN_TYPES[schema.name].type_hash
        definition = MessageType(schema.name, schema.data.decode("utf-8", "replace"), type_hash)
        self.channels[channel.id] = writer.add_connection(
            channel.topic,
            schema.name,
            channel.metadata.get("offered_qos_profiles", ""),
            definition=definition,
        )
        self.topics[channel.id] = channel.topic
        self.report.messages_by_topic.setdefault(channel.topic, 0)

    def add_metadata(self, record: Metadata) -> None:
        if record.name == "diesel_ros":
            self.custom.update(record.metadata)
        elif record.name == "rosbag2":
            try:
                info = yaml.safe_load(record.metadata.get("serialized_metadata", ""))
            except yaml.YAMLError:
                return
            if isinstance(info, dict):
                self.custom.update(custom_data_of(info))
        if self.writer is not None:
            for key, value in self.custom.items():
                self.writer.set_custom_data(key, value)


def _rebuild(stream: BinaryIO, size: int, target: Path, report: RecoverReport) -> None:
    if stream.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
        raise CorruptBagError(f"bag {report.path}: {report.file_name} is not an MCAP file")
    rebuild = _Rebuild(target, report)
    good_end = stream.tell()
    for opcode, body in _records(stream, size, report):
        try:
            if _take(rebuild, opcode, body):
                report.intact = True
                good_end = size
                break
        except BagError:
            raise
        except Exception as exc:  # a damaged record: everything from here on is lost
            report.stop_reason = f"damaged {Opcode(opcode).name.lower()} record: {exc}"
            break
        good_end = stream.tell()
    report.discarded_bytes = max(0, size - good_end)
    writer = rebuild.writer_for("zstd")
    for key, value in rebuild.custom.items():
        writer.set_custom_data(key, value)
    writer.close()


def _take(rebuild: _Rebuild, opcode: int, body: bytes) -> bool:
    """Feed one whole record to ``rebuild``; True once the data section has ended.

    Kept apart from the walk in :func:`_rebuild` so that what counts as damage (any
    exception raised here, a chunk that fails its checksum included) is decided in one
    place there, while the record kinds are told apart here.
    """
    if opcode == Opcode.CHUNK:
        chunk = Chunk.read(ReadDataStream(io.BytesIO(body)))
        if len(chunk.data) != len(body) - 40 - len(chunk.compression):
            raise ValueError("chunk data is shorter than its record")
        for record in breakup_chunk(chunk, validate_crc=True):
            rebuild.add(record, chunk.compression)
        rebuild.report.chunks += 1
        return False
    if opcode in (Opcode.DATA_END, Opcode.FOOTER):
        return True
    plain = _read_plain(opcode, body)
    if plain is not None:
        rebuild.add(plain)
    return False


def _records(stream: BinaryIO, size: int, report: RecoverReport) -> Iterator[tuple[int, bytes]]:
    """Whole records (opcode, body) until the file ends or a record is cut short."""
    while True:
        head = stream.read(_HEADER.size)
        if len(head) < _HEADER.size:
            report.stop_reason = "file ends between records" if head else "no footer"
            return
        opcode, length = _HEADER.unpack(head)
        if length > size - stream.tell():
            report.stop_reason = f"last record cut short ({length} bytes announced)"
            return
        body = stream.read(length)
        try:
            Opcode(opcode)
        except ValueError:
            report.stop_reason = f"unknown record opcode {opcode:#x} (garbage)"
            return
        yield opcode, body


def _read_plain(opcode: int, body: bytes) -> McapRecord | None:
    """Parse a record found outside chunks; only the ones a bag's content needs."""
    data = ReadDataStream(io.BytesIO(body))
    record: McapRecord  # mcap's read() methods are unannotated
    if opcode == Opcode.SCHEMA:
        record = Schema.read(data)
    elif opcode == Opcode.CHANNEL:
        record = Channel.read(data)
    elif opcode == Opcode.MESSAGE:
        record = Message.read(data, len(body))
    elif opcode == Opcode.METADATA:
        record = Metadata.read(data)
    else:
        return None
    return record
