"""What a SIGKILL leaves on disk, at every moment of a recording, and what recover gets.

The writer closes a chunk as soon as the open one would hold more than
``max_open_fraction`` of the messages written, and every closed chunk goes to the
operating system at once. A SIGKILL leaves exactly what the OS has, so a copy of the file
taken right after a write is what a kill at that moment would leave: recovering that copy
must give back at least (1 - fraction) of the messages written, from the first message on.
"""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import pytest

from diesel_ros.bag import BagWriter, WriterError, bag_directories, encode_float64, recover
from diesel_ros.bag.errors import ReaderError

TOPICS = ("/engine/speed", "/engine/intake_pressure", "/engine/airflow", "/engine/opacity")
#: Message counts at which the recording is "killed" (copied as the OS has it).
KILL_POINTS = (1, 2, 3, 7, 50, 199, 200, 201, 202, 450, 1000, 2500, 6001)


def _killed_copy(bag: Path, dest: Path) -> Path:
    """What a SIGKILL now would leave: the bag's files as they are on disk."""
    shutil.copytree(bag, dest)
    return dest


@pytest.mark.parametrize("fraction", [0.005, 0.05])
def test_a_kill_at_any_moment_loses_at_most_the_fraction(tmp_path: Path,
                                                         fraction: float) -> None:
    bag = tmp_path / "bag"
    writer = BagWriter(bag, sample_time_ns=100_000_000, max_open_fraction=fraction)
    ids = [writer.add_connection(t, "std_msgs/msg/Float64") for t in TOPICS]
    written = 0
    points = iter(KILL_POINTS)
    point = next(points)
    for k in range(2000):
        for i, cid in enumerate(ids):
            writer.write(cid, k * 100_000_000, encode_float64(1000.0 + k + 0.1 * i))
            written += 1
            if written == point:
                copy = _killed_copy(bag, tmp_path / f"killed_{written}")
                got = recover(copy).messages
                assert got <= written
                assert got >= math.floor((1.0 - fraction) * written), (written, got)
                point = next(points, -1)
    writer.close()
    assert recover(bag).messages == written and recover(bag).intact


def test_no_fraction_means_chunks_by_size_and_interval_only(tmp_path: Path) -> None:
    """``recover`` rewrites with the rule off: a kill then loses the whole open chunk."""
    writer = BagWriter(tmp_path / "bag", max_open_fraction=None)
    cid = writer.add_connection("/engine/speed", "std_msgs/msg/Float64")
    for k in range(500):  # 5 s of log time: within one 10 s chunk
        writer.write(cid, k * 10_000_000, encode_float64(float(k)))
    assert recover(_killed_copy(tmp_path / "bag", tmp_path / "killed")).messages == 0
    writer.close()


def test_the_fraction_keeps_long_bags_in_few_chunks(tmp_path: Path) -> None:
    writer = BagWriter(tmp_path / "bag", max_open_fraction=0.005)
    ids = [writer.add_connection(t, "std_msgs/msg/Float64") for t in TOPICS]
    n = 0
    for k in range(10_000):
        for cid in ids:
            writer.write(cid, k * 100_000_000, encode_float64(float(k)))
            n += 1
    writer.close()
    chunks = recover(tmp_path / "bag").chunks
    # 200 single-message chunks, then each 0.5 % of the total: 200 ln(N/200) + 200
    assert chunks <= 200 * math.log(n / 200) + 202, chunks


def test_a_floor_of_messages_cuts_the_closes_and_bounds_a_kill(tmp_path: Path) -> None:
    """The recorder keeps one sample (7 messages) open: max(fraction, floor) is lost."""
    counts = {}
    for floor in (0, 7):
        bag = tmp_path / f"bag_{floor}"
        writer = BagWriter(bag, max_open_fraction=0.005, min_open_messages=floor)
        ids = [writer.add_connection(t, "std_msgs/msg/Float64") for t in TOPICS]
        written = 0
        for k in range(3000):
            for cid in ids:
                writer.write(cid, k * 100_000_000, encode_float64(float(k)))
                written += 1
                if floor and written in KILL_POINTS:
                    got = recover(_killed_copy(bag, tmp_path / f"killed_{written}")).messages
                    assert got >= written - max(math.floor(0.005 * written), floor), written
        writer.close()
        counts[floor] = recover(bag).chunks
    assert counts[7] <= 0.8 * counts[0], counts  # 3 000 samples of 7 topics: 1 045 -> 703


def test_a_negative_floor_is_refused(tmp_path: Path) -> None:
    with pytest.raises(WriterError, match="min_open_messages"):
        BagWriter(tmp_path / "bag", min_open_messages=-1)


@pytest.mark.parametrize("bad", [-0.1, 1.5, float("nan")])
def test_a_bad_fraction_is_refused(tmp_path: Path, bad: float) -> None:
    with pytest.raises(WriterError, match="max_open_fraction"):
        BagWriter(tmp_path / "bag", max_open_fraction=bad)


def test_bag_directories_finds_the_bags_of_an_output(tmp_path: Path) -> None:
    for rel in ("physics/baseline/bag", "physics/neural_eta0.2/bag", ".hidden/bag"):
        with BagWriter(tmp_path / "out" / rel) as writer:
            cid = writer.add_connection("/engine/speed", "std_msgs/msg/Float64")
            writer.write(cid, 0, encode_float64(1.0))
    out = tmp_path / "out"
    assert bag_directories(out) == [out / "physics/baseline/bag",
                                    out / "physics/neural_eta0.2/bag"]
    assert bag_directories(out / "physics/baseline/bag") == [out / "physics/baseline/bag"]
    (tmp_path / "empty").mkdir()
    with pytest.raises(ReaderError, match="no bag in"):
        bag_directories(tmp_path / "empty")
    with pytest.raises(ReaderError, match="does not exist"):
        bag_directories(tmp_path / "missing")
