"""BagWriter output reads back with rosbags, mcap + mcap-ros2-support and rclpy."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rclpy.serialization import deserialize_message
from rosbags.highlevel import AnyReader
from std_msgs.msg import Float64, Float64MultiArray

from diesel_ros.bag import BagWriter, WriterError, encode_clock, encode_float64, iter_raw
from diesel_ros.bag.metadata import SAMPLE_TIME_KEY

TS = 100_000_000
TOPICS = ("/engine/speed", "/engine/pump_position")


def _write(path: Path, n: int = 30, **options: object) -> Path:
    with BagWriter(path, **options) as writer:
        ids = [writer.add_connection(t, "std_msgs/msg/Float64") for t in TOPICS]
        clock = writer.add_connection("/clock", "rosgraph_msgs/msg/Clock")
        for k in range(n):
            writer.write(clock, k * TS, encode_clock(k * TS))
            for i, cid in enumerate(ids):
                writer.write(cid, k * TS, encode_float64(k + i / 10))
    return path


def test_rosbags_reads_every_message_on_the_grid(tmp_path: Path) -> None:
    bag = _write(tmp_path / "run")
    with AnyReader([bag]) as reader:
        seen = {t: [] for t in (*TOPICS, "/clock")}
        for connection, log_time, raw in reader.messages():
            msg = reader.deserialize(raw, connection.msgtype)
            is_clock = connection.topic == "/clock"
            value = msg.clock.sec * 10**9 + msg.clock.nanosec if is_clock else msg.data
            seen[connection.topic].append((log_time, value))
    assert seen["/engine/speed"] == [(k * TS, float(k)) for k in range(30)]
    assert seen["/engine/pump_position"] == [(k * TS, k + 0.1) for k in range(30)]
    assert seen["/clock"] == [(k * TS, k * TS) for k in range(30)]


def test_mcap_ros2_decoder_reads_every_message(tmp_path: Path) -> None:
    bag = _write(tmp_path / "run")
    with (bag / "run_0.mcap").open("rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        speeds = [
            (message.log_time, decoded.data)
            for schema, channel, message, decoded in reader.iter_decoded_messages()
            if channel.topic == "/engine/speed"
        ]
        summary = reader.get_summary()
    assert speeds == [(k * TS, float(k)) for k in range(30)]
    assert {s.encoding for s in summary.schemas.values()} == {"ros2msg"}
    assert {c.message_encoding for c in summary.channels.values()} == {"cdr"}
    for channel in summary.channels.values():
        assert channel.metadata["topic_type_hash"].startswith("RIHS01_")
        offered = yaml.safe_load(channel.metadata["offered_qos_profiles"])
        assert offered[0]["reliability"] == "reliable"


def test_rclpy_deserializes_the_stored_bytes(tmp_path: Path) -> None:
    bag = _write(tmp_path / "run")
    values = [
        deserialize_message(m.data, Float64).data
        for m in iter_raw(bag, ["/engine/pump_position"])
    ]
    assert values == [k + 0.1 for k in range(30)]


def test_metadata_yaml_is_rosbag2_version_9(tmp_path: Path) -> None:
    bag = _write(tmp_path / "run", sample_time_ns=TS)
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9
    assert info["storage_identifier"] == "mcap"
    assert info["relative_file_paths"] == ["run_0.mcap"]
    assert info["message_count"] == 90
    assert info["duration"]["nanoseconds"] == 29 * TS
    assert info["custom_data"][SAMPLE_TIME_KEY] == str(TS)
    topic = info["topics_with_message_count"][0]
    assert topic["message_count"] == 30
    assert topic["topic_metadata"]["offered_qos_profiles"][0]["history"] == "keep_last"
    with (bag / "run_0.mcap").open("rb") as stream:
        records = {m.name: m.metadata for m in make_reader(stream).iter_metadata()}
    assert yaml.safe_load(records["rosbag2"]["serialized_metadata"])["message_count"] == 90


def test_sample_time_is_inferred_when_not_given(tmp_path: Path) -> None:
    bag = _write(tmp_path / "run")
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["custom_data"][SAMPLE_TIME_KEY] == str(TS)


@pytest.mark.parametrize("compression", ["zstd", "lz4", "none"])
def test_chunks_close_by_sim_time_interval(tmp_path: Path, compression: str) -> None:
    bag = _write(tmp_path / "run", compression=compression, chunk_interval_ns=10 * TS,
                 max_open_fraction=None)  # the interval alone
    with (bag / "run_0.mcap").open("rb") as stream:
        chunks = make_reader(stream).get_summary().chunk_indexes
    assert len(chunks) == 3
    assert [(c.message_start_time, c.message_end_time) for c in chunks] == [
        (0, 9 * TS), (10 * TS, 19 * TS), (20 * TS, 29 * TS)
    ]
    assert {c.compression for c in chunks} == {"" if compression == "none" else compression}


def test_chunks_close_by_size(tmp_path: Path) -> None:
    bag = _write(tmp_path / "run", n=300, chunk_size=4096, chunk_interval_ns=0,
                 max_open_fraction=None)  # the size alone
    with (bag / "run_0.mcap").open("rb") as stream:
        chunks = make_reader(stream).get_summary().chunk_indexes
    assert len(chunks) > 3
    assert all(c.uncompressed_size < 2 * 4096 for c in chunks)


def test_float64_multiarray_diagnostics_are_readable(tmp_path: Path) -> None:
    from rclpy.serialization import serialize_message

    msg = Float64MultiArray(data=[1.0, 2.0, 3.0])
    with BagWriter(tmp_path / "diag") as writer:
        cid = writer.add_connection("/controller/weights", "std_msgs/msg/Float64MultiArray")
        writer.write(cid, 0, serialize_message(msg))
    with AnyReader([tmp_path / "diag"]) as reader:
        (connection, _, raw), = reader.messages()
        assert list(reader.deserialize(raw, connection.msgtype).data) == [1.0, 2.0, 3.0]


def test_writer_refuses_an_existing_bag(tmp_path: Path) -> None:
    _write(tmp_path / "run")
    with pytest.raises(WriterError, match="already exists"):
        BagWriter(tmp_path / "run")


def test_writer_rejects_bad_use(tmp_path: Path) -> None:
    writer = BagWriter(tmp_path / "run")
    cid = writer.add_connection("/engine/speed", "std_msgs/msg/Float64")
    assert writer.add_connection("/engine/speed", "std_msgs/msg/Float64") == cid
    with pytest.raises(WriterError, match="already in the bag"):
        writer.add_connection("/engine/speed", "std_msgs/msg/Int64")
    with pytest.raises(WriterError, match="unknown connection"):
        writer.write(cid + 7, 0, encode_float64(1.0))
    with pytest.raises(WriterError, match="compression"):
        BagWriter(tmp_path / "other", compression="bz2")
    writer.close()
    writer.close()  # idempotent
    with pytest.raises(WriterError, match="closed"):
        writer.write(cid, 0, encode_float64(1.0))
