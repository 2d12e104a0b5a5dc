"""What ``diesel-ros bag info`` shows: topics, types, counts, duration, compression, Ts.

Counts and times come from metadata.yaml (as ``ros2 bag info`` reads them), compression
and chunk count from the MCAP summary, and the sample time from custom_data, or, for a
bag written by another tool, from the first log-time steps.
"""

from __future__ import annotations

import os
import statistics
from contextlib import closing
from dataclasses import dataclass
from itertools import islice
from pathlib import Path

from mcap.reader import make_reader

from .errors import CorruptBagError
from .metadata import SAMPLE_TIME_KEY, custom_data_of, load_metadata_file
from .reader import bag_files, iter_raw

_NS = 1_000_000_000


@dataclass(frozen=True)
class TopicInfo:
    """One topic of a bag."""

    name: str
    msgtype: str
    count: int


@dataclass(frozen=True)
class BagInfo:
    """Summary of a bag; ``sample_time`` in seconds, ``None`` when it cannot be told."""

    path: Path
    topics: tuple[TopicInfo, ...]
    message_count: int
    start_ns: int
    duration_ns: int
    compression: str
    chunk_count: int
    size_bytes: int
    sample_time: float | None
    sample_time_source: str
    custom_data: dict[str, str]
    ros_distro: str

    def format(self) -> str:
        """Human-readable text in the spirit of ``ros2 bag info``."""
        ts = (
            f"{self.sample_time:g} s ({self.sample_time_source})"
            if self.sample_time is not None
            else "unknown"
        )
        width = max((len(t.name) for t in self.topics), default=0)
        lines = [
            f"Bag:            {self.path}",
            f"Size:           {self.size_bytes} bytes",
            f"Duration:       {self.duration_ns / _NS:.6f} s",
            f"Start:          {self.start_ns / _NS:.6f} s",
            f"Messages:       {self.message_count}",
            f"Compression:    {self.compression} ({self.chunk_count} chunks)",
            f"Sample time:    {ts}",
            f"ROS distro:     {self.ros_distro}",
            "Topics:",
        ]
        lines += [f"  {t.name:<{width}}  {t.msgtype:<28}  {t.count}" for t in self.topics]
        extra = {k: v for k, v in self.custom_data.items() if k != SAMPLE_TIME_KEY}
        if extra:
            lines.append("Custom data:")
            lines += [f"  {k} = {v}" for k, v in sorted(extra.items())]
        return "\n".join(lines)


def bag_info(path: str | os.PathLike[str]) -> BagInfo:
    """Summarize a bag; raises a :class:`BagError` subclass for a missing or damaged one."""
    directory, files = bag_files(path)
    meta = load_metadata_file(directory)
    custom = custom_data_of(meta)
    try:
        topics = tuple(
            TopicInfo(
                str(t["topic_metadata"]["name"]),
                str(t["topic_metadata"]["type"]),
                int(t["message_count"]),
            )
            for t in meta["topics_with_message_count"]
        )
        count = int(meta["message_count"])
        start = int(meta["starting_time"]["nanoseconds_since_epoch"])
        duration = int(meta["duration"]["nanoseconds"])
    except (KeyError, TypeError, ValueError) as exc:
        raise CorruptBagError(f"bag {directory}: metadata.yaml lacks {exc}") from exc
    compressions, chunks = _chunk_summary(directory, files)
    sample_time, source = _sample_time(directory, custom)
    return BagInfo(
        path=directory,
        topics=topics,
        message_count=count,
        start_ns=start,
        duration_ns=duration,
        compression=", ".join(sorted(compressions)) or "none",
        chunk_count=chunks,
        size_bytes=sum(f.stat().st_size for f in files),
        sample_time=sample_time,
        sample_time_source=source,
        custom_data=custom,
        ros_distro=str(meta.get("ros_distro", "")),
    )


def _chunk_summary(directory: Path, files: list[Path]) -> tuple[set[str], int]:
    compressions: set[str] = set()
    chunks = 0
    for file in files:
        try:
            with file.open("rb") as stream:
                summary = make_reader(stream).get_summary()
        except Exception as exc:  # mcap's parse errors: the summary section is damaged
            raise CorruptBagError(
                f"bag {directory}: {file.name} has a damaged summary: {exc}"
            ) from exc
        if summary is None:
            continue
        chunks += len(summary.chunk_indexes)
        compressions |= {c.compression or "none" for c in summary.chunk_indexes}
    return compressions, chunks


def _sample_time(directory: Path, custom: dict[str, str]) -> tuple[float | None, str]:
    stored = custom.get(SAMPLE_TIME_KEY, "")
    if stored.isdigit() and int(stored) > 0:
        return int(stored) / _NS, "custom_data"
    last: dict[str, int] = {}
    steps: list[int] = []
    with closing(iter_raw(directory)) as messages:
        for topic, _, log_time, _ in islice(messages, 2000):
            if topic in last and log_time > last[topic]:
                steps.append(log_time - last[topic])
            last[topic] = log_time
    if not steps:
        return None, "unknown"
    return statistics.median(steps) / _NS, "median log-time step"
