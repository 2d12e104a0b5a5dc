"""The recorder node in process: every sample on the k*Ts grid, readable by three readers."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from rosbags.highlevel import AnyReader
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64, Float64MultiArray, Int64

from diesel_ros import topics
from diesel_ros.bag import bag_info, iter_raw, read_signals
from diesel_ros.nodes.parameters import ParameterError, overrides
from diesel_ros.nodes.qos import SAMPLE_QOS
from diesel_ros.nodes.recorder import Recorder

TS_NS = 100_000_000
ORDER = (*topics.ENGINE_OUTPUTS, topics.PUMP_POSITION)


class FakeEngine:
    """Publishes sample k as the engine does: /clock = k*Ts, the outputs, then the pump."""

    def __init__(self, ctx: object) -> None:
        self.node = Node("fake_engine", context=ctx)
        self.clock = self.node.create_publisher(Clock, topics.CLOCK, SAMPLE_QOS)
        self.pubs = [self.node.create_publisher(Float64, t, SAMPLE_QOS) for t in ORDER]

    def matched(self) -> bool:
        return all(p.get_subscription_count() for p in (self.clock, *self.pubs))

    def publish(self, k: int) -> None:
        stamp = Clock()
        stamp.clock.sec, stamp.clock.nanosec = divmod(k * TS_NS, 1_000_000_000)
        self.clock.publish(stamp)
        for i, pub in enumerate(self.pubs):
            pub.publish(Float64(data=value(k, i)))


def value(k: int, i: int) -> float:
    return 1000.0 * i + k + 0.25


def _start(executor, spin, ctx, out: Path, **params: object) -> tuple[Recorder, FakeEngine]:
    recorder = Recorder(context=ctx, parameter_overrides=overrides(output=str(out), **params))
    engine = FakeEngine(ctx)
    executor.add_node(recorder)
    executor.add_node(engine.node)
    assert spin(executor, engine.matched)
    return recorder, engine


def _run(executor, spin, recorder, engine, n: int, burst: int) -> None:
    for first in range(0, n, burst):
        for k in range(first, min(n, first + burst)):
            engine.publish(k)
        expected = min(n, first + burst) * len(ORDER)
        assert spin(executor, lambda expected=expected: recorder.received >= expected)


def test_every_sample_reads_back_with_rosbags_mcap_and_rclpy(
    executor, spin, ros_context, tmp_path
) -> None:
    n = 120
    recorder, engine = _start(executor, spin, ros_context, tmp_path / "bag", chunk_interval=3.0,
                              max_open_fraction=1.0)  # chunks by the interval alone
    _run(executor, spin, recorder, engine, n, burst=40)  # the recorder lags a whole burst
    live_hash = str(engine.node.get_publishers_info_by_topic(topics.SPEED)[0].topic_type_hash)
    recorder.close()
    assert recorder.lost == 0
    bag = tmp_path / "bag"
    expected = {t: [(k * TS_NS, value(k, i)) for k in range(n)] for i, t in enumerate(ORDER)}

    with AnyReader([bag]) as reader:  # rosbags, which also checks the type hashes
        got: dict[str, list] = {t: [] for t in ORDER}
        for conn, stamp, raw in reader.messages():
            got[conn.topic].append((stamp, reader.deserialize(raw, conn.msgtype).data))
    assert got == expected

    with (bag / "bag_0.mcap").open("rb") as stream:  # mcap + mcap-ros2-support
        mcap = make_reader(stream, decoder_factories=[DecoderFactory()])
        got = {t: [] for t in ORDER}
        for _, channel, message, decoded in mcap.iter_decoded_messages():
            got[channel.topic].append((message.log_time, decoded.data))
            assert channel.metadata["topic_type_hash"] == live_hash
        summary = mcap.get_summary()
    assert got == expected
    chunks = summary.chunk_indexes  # the 3 s interval alone (max_open_fraction:=1.0)
    assert len(chunks) == 4 and all(c.compression == "zstd" for c in chunks)
    assert all(c.message_end_time - c.message_start_time < 3 * 10**9 for c in chunks)

    got = {t: [] for t in ORDER}  # rclpy's own deserializer
    for m in iter_raw(bag):
        got[m.topic].append((m.log_time_ns, deserialize_message(m.data, Float64).data))
    assert got == expected

    signals = read_signals(bag)
    assert (signals.sample_time, signals.start_index, signals.n_samples) == (0.1, 0, n)
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    offered = info["topics_with_message_count"][0]["topic_metadata"]["offered_qos_profiles"]
    assert offered[0]["reliability"] == "reliable"
    assert bag_info(bag).custom_data["diesel_ros.lost_messages"] == "0"


def test_controller_topics_are_discovered_and_others_ignored(
    executor, spin, ros_context, tmp_path
) -> None:
    recorder, engine = _start(
        executor, spin, ros_context, tmp_path / "bag", discovery_period=0.05, sample_time=0.1
    )
    diag = engine.node.create_publisher(Float64MultiArray, "/controller/weights", SAMPLE_QOS)
    other = engine.node.create_publisher(Float64, "/elsewhere/x", SAMPLE_QOS)
    assert spin(executor, lambda: diag.get_subscription_count() > 0)
    for k in range(3):
        engine.publish(k)
        diag.publish(Float64MultiArray(data=[float(k), 2.0]))
        other.publish(Float64(data=1.0))
    assert spin(executor, lambda: recorder.received >= 3 * (len(ORDER) + 1))
    recorder.close()
    with AnyReader([tmp_path / "bag"]) as reader:
        rows = [
            (conn.topic, stamp, list(reader.deserialize(raw, conn.msgtype).data))
            for conn, stamp, raw in reader.messages()
            if conn.topic == "/controller/weights"
        ]
        assert "/elsewhere/x" not in {conn.topic for conn in reader.connections}
    assert rows == [("/controller/weights", k * TS_NS, [float(k), 2.0]) for k in range(3)]


def test_losses_are_counted_and_published(executor, spin, ros_context, tmp_path) -> None:
    recorder, engine = _start(executor, spin, ros_context, tmp_path / "bag", queue_depth=2)
    reports: list[int] = []
    engine.node.create_subscription(Int64, "/recorder/lost", lambda m: reports.append(m.data), 10)
    engine.publish(0)
    assert spin(executor, lambda: recorder.received == len(ORDER))
    for k in range(1, 40):  # far more than a queue of two holds
        engine.publish(k)
    assert spin(executor, lambda: bool(reports) and reports[-1] > 0, timeout=10.0)
    recorder.close()
    assert recorder.lost > 0
    assert int(bag_info(tmp_path / "bag").custom_data["diesel_ros.lost_messages"]) == recorder.lost


def test_events_executor_records_with_reception_stamps(ros_context, spin, tmp_path) -> None:
    from rclpy.experimental import EventsExecutor

    executor = EventsExecutor(context=ros_context)
    try:
        recorder, engine = _start(executor, spin, ros_context, tmp_path / "bag", stamp="reception")
        _run(executor, spin, recorder, engine, 30, burst=1)  # the lockstep pace
        recorder.close()
        assert read_signals(tmp_path / "bag").n_samples == 30
    finally:
        for node in list(executor.get_nodes()):
            executor.remove_node(node)
            node.destroy_node()
        executor.shutdown()


def test_an_existing_output_is_a_parameter_error(ros_context, tmp_path) -> None:
    (tmp_path / "bag").mkdir()
    (tmp_path / "bag" / "something").write_text("x")
    with pytest.raises(ParameterError, match="output"):
        Recorder(context=ros_context, parameter_overrides=overrides(output=str(tmp_path / "bag")))
