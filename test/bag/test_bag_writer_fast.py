"""BagWriter's packed message path writes the very bytes mcap's add_message would."""

from __future__ import annotations

from pathlib import Path

import pytest

from diesel_ros.bag import BagWriter, read_signals
from diesel_ros.bag.cdr import encode_float64

TOPICS = ("/engine/speed", "/engine/opacity", "/engine/pump_position")


def _write(path: Path, packed: bool, compression: str) -> bytes:
    writer = BagWriter(path, compression=compression, chunk_size=4096,
                       chunk_interval_ns=2_000_000_000)
    assert writer.packed  # the mcap pinned here has the internals the packed path uses
    writer.packed = packed
    ids = [writer.add_connection(t, "std_msgs/msg/Float64") for t in TOPICS]
    for k in range(700):
        for i, cid in enumerate(ids):
            # a late message now and then: the chunk's and file's time bounds must follow
            t = (k - (k % 97 == 5)) * 100_000_000
            writer.write(cid, t, encode_float64(1000.0 * i + k))
    writer.close()
    return (path / writer.file_name).read_bytes()


@pytest.mark.parametrize("compression", ["zstd", "none"])
def test_packed_and_add_message_files_are_byte_identical(tmp_path: Path,
                                                         compression: str) -> None:
    packed = _write(tmp_path / "a" / "bag", True, compression)  # same name: it is in the file
    plain = _write(tmp_path / "b" / "bag", False, compression)
    assert packed == plain
    assert len(packed) > 10_000  # many chunks: the fraction rule and the size cap both closed


def test_a_packed_bag_reads_back_every_sample(tmp_path: Path) -> None:
    with BagWriter(tmp_path / "bag", sample_time_ns=100_000_000) as writer:
        ids = [writer.add_connection(t, "std_msgs/msg/Float64") for t in TOPICS]
        for k in range(300):
            for i, cid in enumerate(ids):
                writer.write(cid, k * 100_000_000, encode_float64(1000.0 * i + k))
    got = read_signals(tmp_path / "bag")
    assert got.n_samples == 300
    assert list(got.signals["opacity"][:3]) == [1000.0, 1001.0, 1002.0]
