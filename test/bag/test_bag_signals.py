"""read_signals: arrays on the k*Ts grid, and a named failure for every broken sample."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from diesel_ros.bag import (
    BagWriter,
    ReaderError,
    SampleError,
    encode_float64,
    read_signals,
    write_signals,
)

TS = 100_000_000
SPEED, PUMP = "/engine/speed", "/engine/pump_position"


def _bag(path: Path, stamps: dict[str, list[int]], **options: object) -> Path:
    with BagWriter(path, **options) as writer:
        ids = {t: writer.add_connection(t, "std_msgs/msg/Float64") for t in stamps}
        events = sorted((s, t) for t, ks in stamps.items() for s in ks)
        for stamp, topic in events:
            writer.write(ids[topic], stamp, encode_float64(stamp / TS))
    return path


def test_round_trip_of_write_signals(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    signals = {"speed": rng.normal(size=40), "pump_position": rng.uniform(size=40)}
    write_signals(tmp_path / "b", signals, sample_time=0.05, start_index=7)
    got = read_signals(tmp_path / "b")
    assert got.sample_time == 0.05
    assert (got.start_index, got.n_samples) == (7, 40)
    np.testing.assert_array_equal(got.signals["speed"], signals["speed"])
    np.testing.assert_array_equal(got["pump_position"], signals["pump_position"])
    np.testing.assert_allclose(got.time, (7 + np.arange(40)) * 0.05)


def test_sample_time_is_the_median_step_without_custom_data(tmp_path: Path) -> None:
    bag = _bag(tmp_path / "b", {SPEED: [k * TS for k in range(5)]}, sample_time_ns=None)
    (bag / "metadata.yaml").write_text(
        (bag / "metadata.yaml").read_text().replace("diesel_ros.sample_time_ns", "other")
    )
    assert read_signals(bag).sample_time == 0.1


def test_passed_sample_time_wins_and_off_grid_is_named(tmp_path: Path) -> None:
    bag = _bag(tmp_path / "b", {SPEED: [k * TS for k in range(5)]})
    assert read_signals(bag, sample_time=0.1).n_samples == 5
    with pytest.raises(SampleError, match=r"sample 1 .* missing"):
        read_signals(bag, sample_time=0.05)
    with pytest.raises(SampleError, match=r"/engine/speed.*not on the sample grid"):
        read_signals(bag, sample_time=0.03)


def test_missing_sample_is_named(tmp_path: Path) -> None:
    bag = _bag(tmp_path / "b", {SPEED: [k * TS for k in range(10)],
                                PUMP: [k * TS for k in range(10) if k not in (4, 5)]})
    with pytest.raises(SampleError) as err:
        read_signals(bag)
    assert err.value.topic == PUMP and err.value.sample == 4
    assert str(bag) in str(err.value) and "missing (2 sample(s)" in str(err.value)


def test_duplicated_sample_is_named(tmp_path: Path) -> None:
    with BagWriter(tmp_path / "b", sample_time_ns=TS) as writer:
        cid = writer.add_connection(SPEED, "std_msgs/msg/Float64")
        for k in [*range(7), 6, 7, 8]:
            writer.write(cid, k * TS, encode_float64(float(k) + writer.message_count))
    with pytest.raises(SampleError, match=r"/engine/speed: sample 6 .* duplicated") as err:
        read_signals(tmp_path / "b")
    assert err.value.sample == 6


def test_identical_resends_are_collapsed_and_counted(tmp_path: Path) -> None:
    with BagWriter(tmp_path / "b", sample_time_ns=TS) as writer:
        cid = writer.add_connection(SPEED, "std_msgs/msg/Float64")
        for _ in range(3):  # sample 0 sent three times before the loop started
            writer.write(cid, 0, encode_float64(0.0))
        for k in range(1, 5):
            writer.write(cid, k * TS, encode_float64(float(k)))
    got = read_signals(tmp_path / "b")
    assert (got.n_samples, got.resent) == (5, 2)
    np.testing.assert_array_equal(got["speed"], np.arange(5.0))


def test_ragged_edges_of_one_sample_are_trimmed(tmp_path: Path) -> None:
    # The recorder started after /engine/speed of sample 0 and stopped before the pump of 9.
    bag = _bag(tmp_path / "b", {SPEED: [k * TS for k in range(1, 10)],
                                PUMP: [k * TS for k in range(0, 9)]}, sample_time_ns=TS)
    got = read_signals(bag)
    assert (got.start_index, got.n_samples) == (1, 8)
    np.testing.assert_array_equal(got["speed"], np.arange(1, 9, dtype=float))
    np.testing.assert_array_equal(got["pump_position"], np.arange(1, 9, dtype=float))


def test_topics_that_do_not_overlap_are_refused(tmp_path: Path) -> None:
    bag = _bag(tmp_path / "b", {SPEED: [k * TS for k in range(20)],
                                PUMP: [k * TS for k in range(5, 20)]}, sample_time_ns=TS)
    with pytest.raises(SampleError, match=r"/engine/pump_position starts at sample 5") as err:
        read_signals(bag)
    assert (err.value.topic, err.value.sample) == (PUMP, 0)
    late_end = _bag(tmp_path / "c", {SPEED: [k * TS for k in range(20)],
                                     PUMP: [k * TS for k in range(15)]}, sample_time_ns=TS)
    with pytest.raises(SampleError, match=r"/engine/pump_position ends at sample 14.*15\.\.19"):
        read_signals(late_end)
    assert read_signals(bag, topics=[SPEED]).n_samples == 20


def test_unknown_topic_and_wrong_type_are_reader_errors(tmp_path: Path) -> None:
    bag = _bag(tmp_path / "b", {SPEED: [0, TS]})
    with pytest.raises(ReaderError, match="has no topic /engine/opacity"):
        read_signals(bag, topics=["/engine/opacity"])
    with BagWriter(tmp_path / "c") as writer:
        cid = writer.add_connection(SPEED, "std_msgs/msg/String")
        writer.write(cid, 0, b"\0\1\0\0\1\0\0\0\0\0\0\0")
    with pytest.raises(ReaderError, match="is not std_msgs/msg/Float64"):
        read_signals(tmp_path / "c")
