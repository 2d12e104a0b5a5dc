"""A bag's signals as numpy arrays on the sample grid, for identification (paper section 2).

Identification needs u(k) and y(k) for the same k with nothing missing: a lost sample
would silently shift every regressor after it. So every topic's log times must fall on
the grid k*Ts, one message per sample, and the topics must cover the same samples; the
first failure is reported with the bag, topic and sample index. Only the edges may
differ by one sample, as a recorder started or stopped between two topics of a sample
sees them, and are trimmed. ``write_signals`` is the inverse, for tests and sample bags.
"""

from __future__ import annotations

import os
import statistics
from collections.abc import Collection, Mapping
from dataclasses import dataclass
from itertools import pairwise
from pathlib import Path

import numpy as np

from ..topics import ENGINE_OUTPUTS, PUMP_POSITION, SIGNAL_OF_TOPIC, TOPIC_OF_SIGNAL
from .cdr import FLOAT64_SIZE, decode_float64, encode_float64
from .errors import CorruptBagError, ReaderError, SampleError, WriterError
from .metadata import SAMPLE_TIME_KEY, custom_data_of, load_metadata_file
from .reader import iter_raw
from .writer import BagWriter

FLOAT64 = "std_msgs/msg/Float64"
_NS = 1_000_000_000
_LE_FLOAT64 = np.dtype([("header", "<u4"), ("data", "<f8")])
_LE_HEADER = int.from_bytes(b"\x00\x01\x00\x00", "little")


@dataclass(frozen=True)
class BagSignals:
    """Signals of one bag on a common grid: ``signals[name][i]`` is sample ``start_index + i``.

    ``sample_time`` is Ts in seconds; sample k was logged at k*Ts. ``resent`` counts
    messages dropped as byte-identical repeats of the one before on the same topic and
    sample (a resend, as the engine does with sample 0 until the loop starts); a repeat
    with other bytes is a duplicated sample and an error.
    """

    path: Path
    signals: dict[str, np.ndarray]
    sample_time: float
    start_index: int
    n_samples: int
    resent: int = 0

    @property
    def time(self) -> np.ndarray:
        """Time of each sample in seconds (k*Ts)."""
        return (self.start_index + np.arange(self.n_samples)) * self.sample_time

    def __getitem__(self, name: str) -> np.ndarray:
        return self.signals[name]


def signal_name(topic: str) -> str:
    """The signal a topic carries: SIGNAL_OF_TOPIC, else the topic with ``/`` as ``_``."""
    return SIGNAL_OF_TOPIC.get(topic) or topic.strip("/").replace("/", "_")


def read_signals(
    path: str | os.PathLike[str],
    *,
    topics: Collection[str] | None = None,
    sample_time: float | None = None,
) -> BagSignals:
    """Read Float64 topics of a bag as arrays on the k*Ts grid, checking every sample.

    Args:
        path: The bag directory.
        topics: Topics to read; default every topic of SIGNAL_OF_TOPIC the bag holds.
        sample_time: Ts in seconds; default the bag's custom_data, else the median step.

    Raises:
        SampleError: A sample is missing, duplicated or off the grid, or topics do not
            cover the same samples (the message names bag, topic and sample).
        ReaderError: The bag lacks a topic, a topic is not Float64, or Ts is unknown.
        CorruptBagError: The bag is damaged (TruncatedBagError: run ``bag recover``).
    """
    bag = Path(path)
    times: dict[str, list[int]] = {}
    payloads: dict[str, list[bytes]] = {}
    selected = None if topics is None else list(topics)
    resent = 0
    for topic, msgtype, log_time, data in iter_raw(bag, selected):
        if topic not in times:
            if selected is None and topic not in SIGNAL_OF_TOPIC:
                continue
            if msgtype != FLOAT64:
                raise ReaderError(f"bag {bag}, topic {topic}: type {msgtype} is not {FLOAT64}")
            times[topic], payloads[topic] = [], []
        stamps, values = times[topic], payloads[topic]
        if stamps and stamps[-1] == log_time and values[-1] == data:
            resent += 1  # the engine resends sample 0 until the loop starts: same bytes
            continue
        stamps.append(log_time)
        values.append(data)
    if not times:
        raise ReaderError(f"bag {bag} holds no messages on the signal topics")
    ts_ns = _sample_time_ns(bag, times, sample_time)
    ranges = {
        topic: _grid_indices(bag, topic, np.asarray(stamps, dtype=np.int64), ts_ns)
        for topic, stamps in times.items()
    }
    first, last = _common_range(bag, ranges)
    signals: dict[str, np.ndarray] = {}
    for topic, indices in ranges.items():
        decoded = _decode(bag, topic, payloads[topic])
        keep = (indices >= first) & (indices <= last)
        signals[signal_name(topic)] = decoded[keep]
    return BagSignals(bag, signals, ts_ns / _NS, int(first), int(last - first + 1), resent)


def _sample_time_ns(bag: Path, times: dict[str, list[int]], given: float | None) -> int:
    if given is not None:
        if not given > 0:
            raise ReaderError(f"sample_time must be positive, got {given}")
        return round(given * _NS)
    stored = custom_data_of(load_metadata_file(bag)).get(SAMPLE_TIME_KEY)
    if stored is not None:
        try:
            if int(stored) > 0:
                return int(stored)
        except ValueError:
            pass
        raise CorruptBagError(
            f"bag {bag}: custom_data {SAMPLE_TIME_KEY}={stored!r} is not a positive integer"
        )
    steps = [b - a for v in times.values() for a, b in pairwise(v) if b > a]
    if not steps:
        raise ReaderError(
            f"bag {bag}: cannot infer the sample time from a single sample; pass sample_time"
        )
    return int(statistics.median(steps))


def _grid_indices(bag: Path, topic: str, times: np.ndarray, ts_ns: int) -> np.ndarray:
    """Sample index k of each message, after checking one message per consecutive k."""
    k = (times + ts_ns // 2) // ts_ns
    off = np.abs(times - k * ts_ns)
    tolerance = max(ts_ns // 1000, 1)
    if (bad := np.flatnonzero(off > tolerance)).size:
        i = int(bad[0])
        raise SampleError(
            f"bag {bag}, topic {topic}: message at t = {times[i] / _NS:.9f} s is not on the "
            f"sample grid k*{ts_ns / _NS:g} s (nearest sample {int(k[i])}); wrong sample_time?",
            bag=str(bag), topic=topic, sample=int(k[i]),
        )
    step = np.diff(k)
    if (dup := np.flatnonzero(step == 0)).size:
        sample = int(k[dup[0]])
        raise SampleError(
            f"bag {bag}, topic {topic}: sample {sample} (t = {sample * ts_ns / _NS:g} s) is "
            f"duplicated with different values ({dup.size} duplicate(s) in all)",
            bag=str(bag), topic=topic, sample=sample,
        )
    if (gap := np.flatnonzero(step > 1)).size:
        sample = int(k[gap[0]]) + 1
        missing = int((step[gap] - 1).sum())
        raise SampleError(
            f"bag {bag}, topic {topic}: sample {sample} (t = {sample * ts_ns / _NS:g} s) is "
            f"missing ({missing} sample(s) missing in all)",
            bag=str(bag), topic=topic, sample=sample,
        )
    return k


def _common_range(bag: Path, ranges: Mapping[str, np.ndarray]) -> tuple[int, int]:
    """The samples every topic has; the edges may differ by one sample, no more."""
    starts = {topic: int(k[0]) for topic, k in ranges.items()}
    ends = {topic: int(k[-1]) for topic, k in ranges.items()}
    late, early = max(starts, key=starts.__getitem__), min(starts, key=starts.__getitem__)
    if starts[late] - starts[early] > 1:
        raise SampleError(
            f"bag {bag}, topic {late} starts at sample {starts[late]} but {early} at sample "
            f"{starts[early]}: {late} lacks samples {starts[early]}..{starts[late] - 1}; "
            f"pass topics= that were recorded together",
            bag=str(bag), topic=late, sample=starts[early],
        )
    short, long = min(ends, key=ends.__getitem__), max(ends, key=ends.__getitem__)
    if ends[long] - ends[short] > 1:
        raise SampleError(
            f"bag {bag}, topic {short} ends at sample {ends[short]} but {long} at sample "
            f"{ends[long]}: {short} lacks samples {ends[short] + 1}..{ends[long]}; "
            f"pass topics= that were recorded together",
            bag=str(bag), topic=short, sample=ends[short] + 1,
        )
    first, last = starts[late], ends[short]
    if last < first:
        raise SampleError(
            f"bag {bag}: the topics share no sample", bag=str(bag), topic="", sample=first
        )
    return first, last


def _decode(bag: Path, topic: str, payloads: list[bytes]) -> np.ndarray:
    """Float64 payloads to an array: one numpy view in the usual case, else one by one."""
    if all(len(p) == FLOAT64_SIZE for p in payloads):
        packed = np.frombuffer(b"".join(payloads), dtype=_LE_FLOAT64)
        if (packed["header"] == _LE_HEADER).all():
            return packed["data"].astype(np.float64)
    try:
        return np.array([decode_float64(p) for p in payloads], dtype=np.float64)
    except ValueError as exc:
        raise CorruptBagError(f"bag {bag}, topic {topic}: {exc}") from exc


def write_signals(
    path: str | os.PathLike[str],
    signals: Mapping[str, np.ndarray],
    *,
    sample_time: float,
    start_index: int = 0,
    compression: str = "zstd",
) -> Path:
    """Write signals (names as in SIGNAL_OF_TOPIC) as a bag, in the engine's order per sample.

    Sample k of every signal is logged at k*Ts: engine outputs first, then the pump
    position, then the other signals, as the lockstep loop publishes them.
    """
    order = [*ENGINE_OUTPUTS, PUMP_POSITION]
    by_topic = {}
    for name, values in signals.items():
        if name not in TOPIC_OF_SIGNAL:
            raise WriterError(f"unknown signal {name!r}; known: {sorted(TOPIC_OF_SIGNAL)}")
        by_topic[TOPIC_OF_SIGNAL[name]] = np.asarray(values, dtype=np.float64).ravel()
    lengths = {len(v) for v in by_topic.values()}
    if len(lengths) > 1:
        raise WriterError(f"signals differ in length: {sorted(lengths)}")
    topics = sorted(by_topic, key=lambda t: order.index(t) if t in order else len(order))
    ts_ns = round(sample_time * _NS)
    with BagWriter(path, compression=compression, sample_time_ns=ts_ns) as writer:
        ids = [writer.add_connection(t, FLOAT64) for t in topics]
        columns = [by_topic[t] for t in topics]
        for i in range(lengths.pop() if lengths else 0):
            stamp = (start_index + i) * ts_ns
            for cid, column in zip(ids, columns, strict=True):
                writer.write(cid, stamp, encode_float64(float(column[i])))
    return Path(path)
