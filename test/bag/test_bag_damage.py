"""Truncated, corrupt and unfinished bags: a BagError with a clear message, and recovery."""

from __future__ import annotations

import random
import shutil
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from diesel_ros.bag import (
    BagError,
    BagWriter,
    CorruptBagError,
    ReaderError,
    TruncatedBagError,
    bag_info,
    encode_float64,
    iter_raw,
    read_signals,
    recover,
    write_signals,
)

TS = 100_000_000
N = 400


@pytest.fixture(scope="module")
def good_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("good") / "run"
    # Chunks by interval only (whole samples each, which the cut test counts on); the
    # fraction rule's tiny first chunks are covered by test_bag_durability.py.
    with BagWriter(path, chunk_interval_ns=50 * TS, sample_time_ns=TS,
                   max_open_fraction=None) as writer:
        ids = [writer.add_connection(t, "std_msgs/msg/Float64")
               for t in ("/engine/speed", "/engine/pump_position")]
        for k in range(N):
            for cid in ids:
                writer.write(cid, k * TS, encode_float64(float(k)))
    return path


def _copy(bag: Path, to: Path) -> Path:
    return Path(shutil.copytree(bag, to))


def _messages(bag: Path) -> list[tuple[str, int, bytes]]:
    return [(m.topic, m.log_time_ns, m.data) for m in iter_raw(bag)]


def _chunk_ends(bag: Path) -> list[tuple[int, int]]:
    """(end offset, message end time) of every chunk, from the summary."""
    with (bag / "run_0.mcap").open("rb") as stream:
        summary = make_reader(stream).get_summary()
    return [(c.chunk_start_offset + c.chunk_length, c.message_end_time)
            for c in summary.chunk_indexes]


def test_truncated_at_random_offsets_is_a_clear_error_and_recovers(
    good_bag: Path, tmp_path: Path
) -> None:
    original = _messages(good_bag)
    data = (good_bag / "run_0.mcap").read_bytes()
    chunks = _chunk_ends(good_bag)
    rng = random.Random(1234)
    for i, cut in enumerate(sorted(rng.sample(range(1, len(data) - 1), 12))):
        bag = _copy(good_bag, tmp_path / f"cut{i}")
        (bag / "run_0.mcap").write_bytes(data[:cut])
        with pytest.raises(TruncatedBagError, match=r"ends early.*bag recover"):
            read_signals(bag)
        with pytest.raises(TruncatedBagError):
            bag_info(bag)
        if cut < 8:
            with pytest.raises(CorruptBagError, match="not an MCAP file"):
                recover(bag)
            continue
        report = recover(bag)
        recovered = _messages(bag)
        assert recovered == original[: len(recovered)], "recovery must be a prefix"
        complete = [end_time for end, end_time in chunks if end <= cut]
        expected = sum(1 for _, t, _ in original if complete and t <= complete[-1])
        assert len(recovered) >= expected
        assert report.messages == len(recovered)


def test_corrupt_bytes_give_bag_errors_only(good_bag: Path, tmp_path: Path) -> None:
    data = bytearray((good_bag / "run_0.mcap").read_bytes())
    rng = random.Random(99)
    failures = 0
    for i in range(25):
        damaged = bytearray(data)
        for offset in rng.sample(range(8, len(data) - 8), 3):
            damaged[offset] ^= 0xFF
        bag = _copy(good_bag, tmp_path / f"bad{i}")
        (bag / "run_0.mcap").write_bytes(bytes(damaged))
        try:
            read_signals(bag)
            bag_info(bag)
        except BagError as exc:
            failures += 1
            assert str(bag) in str(exc)
    assert failures > 0


def test_flipped_chunk_byte_is_corrupt(good_bag: Path, tmp_path: Path) -> None:
    bag = _copy(good_bag, tmp_path / "flip")
    data = bytearray((bag / "run_0.mcap").read_bytes())
    data[_chunk_ends(good_bag)[1][0] - 20] ^= 0x55
    (bag / "run_0.mcap").write_bytes(bytes(data))
    with pytest.raises(CorruptBagError, match=str(bag)):
        read_signals(bag)


def test_metadata_problems(good_bag: Path, tmp_path: Path) -> None:
    with pytest.raises(ReaderError, match="does not exist"):
        read_signals(tmp_path / "nothing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(ReaderError, match="not a bag"):
        read_signals(tmp_path / "empty")
    bag = _copy(good_bag, tmp_path / "nometa")
    (bag / "metadata.yaml").unlink()
    with pytest.raises(TruncatedBagError, match=r"no metadata\.yaml.*bag recover"):
        read_signals(bag)
    recover(bag)
    assert len(_messages(bag)) == 2 * N
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: [\n")
    with pytest.raises(CorruptBagError, match=r"metadata\.yaml is unreadable"):
        bag_info(bag)


def test_unfinished_writer_is_recovered_to_its_last_closed_chunk(tmp_path: Path) -> None:
    writer = BagWriter(tmp_path / "live", chunk_interval_ns=10 * TS, custom_data={"run": "7"},
                       max_open_fraction=None)  # the interval alone: 9 closed chunks
    cid = writer.add_connection("/engine/speed", "std_msgs/msg/Float64")
    for k in range(95):
        writer.write(cid, k * TS, encode_float64(float(k)))
    killed = _copy(tmp_path / "live", tmp_path / "killed")  # what a SIGKILL leaves now
    writer.close()
    report = recover(killed)
    assert not report.intact and report.chunks == 9
    got = read_signals(killed)
    np.testing.assert_array_equal(got["speed"], np.arange(90, dtype=float))
    assert got.sample_time == 0.1
    assert bag_info(killed).custom_data["run"] == "7"


def test_recover_leaves_an_intact_bag_as_it_was(tmp_path: Path) -> None:
    bag = write_signals(tmp_path / "b", {"speed": np.arange(30.0)}, sample_time=0.2)
    before = _messages(bag)
    report = recover(bag)
    assert report.intact and report.discarded_bytes == 0
    assert _messages(bag) == before
    assert read_signals(bag).sample_time == 0.2
