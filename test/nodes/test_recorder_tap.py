"""In-process recording: tapped publishers hand the recorder their bytes, stamped exactly.

The session taps every publisher of a recorded topic and /clock; the recorder then reads
none of them from DDS, writes each message at the newest tapped /clock, and refuses taps
where it would also acknowledge (an engine waiting for an ack nobody sends would stall).
"""

from __future__ import annotations

from pathlib import Path

import pytest
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64, Int64

from diesel_ros import topics
from diesel_ros.bag import iter_raw, read_signals
from diesel_ros.nodes.parameters import ParameterError, overrides
from diesel_ros.nodes.qos import SAMPLE_QOS
from diesel_ros.nodes.recorder import Recorder
from diesel_ros.nodes.recorder_tap import message_type_name, serialized, tap_publisher

TS_NS = 100_000_000


def _clock(k: int) -> Clock:
    stamp = Clock()
    stamp.clock.sec, stamp.clock.nanosec = divmod(k * TS_NS, 1_000_000_000)
    return stamp


@pytest.mark.parametrize("msg", [Float64(data=-2.5), _clock(37), Int64(data=-9), b"\x00\x01"])
def test_serialized_is_what_rclpy_publishes(msg: object) -> None:
    want = msg if isinstance(msg, bytes) else serialize_message(msg)
    assert serialized(msg) == want


def test_message_type_names_are_the_bag_names() -> None:
    assert message_type_name(Float64) == "std_msgs/msg/Float64"
    assert message_type_name(Clock) == "rosgraph_msgs/msg/Clock"


def test_tapped_messages_are_written_at_their_clock_and_not_read_twice(
        executor, spin, ros_context, tmp_path: Path) -> None:
    from rclpy.node import Node

    recorder = Recorder(context=ros_context, parameter_overrides=overrides(
        output=str(tmp_path / "bag"), sample_time=0.1, discovery_period=0.0))
    source = Node("source", context=ros_context)
    executor.add_node(recorder)
    executor.add_node(source)
    clock = source.create_publisher(Clock, topics.CLOCK, SAMPLE_QOS)
    pubs = [source.create_publisher(Float64, t, SAMPLE_QOS)
            for t in (topics.SPEED, topics.PUMP_POSITION)]
    other = source.create_publisher(Float64, "/elsewhere/x", SAMPLE_QOS)
    for pub in (clock, *pubs, other):
        sink = recorder.tap(pub.topic_name, message_type_name(pub.msg_type))
        assert (sink is None) == (pub is other)  # not recorded: left alone
        if sink is not None:
            tap_publisher(pub, sink)
    assert recorder._readers is not None
    assert not set(recorder._readers.topics()) & {topics.CLOCK, topics.SPEED,
                                                   topics.PUMP_POSITION}
    assert recorder._readers.wake_topics == ()  # /clock's wake subscription went too
    with pytest.raises(TypeError):
        pubs[0].publish(Int64(data=1))
    for k in range(5):
        clock.publish(_clock(k))
        pubs[0].publish(Float64(data=float(k)))
        pubs[1].publish(Float64(data=k / 10))
    spin(executor, lambda: False, timeout=0.2)  # what DDS delivers must not be written again
    recorder.close()
    got = [(m.topic, m.log_time_ns) for m in iter_raw(tmp_path / "bag")]
    assert sorted(got) == sorted((t, k * TS_NS) for k in range(5)
                                 for t in (topics.SPEED, topics.PUMP_POSITION))
    assert list(read_signals(tmp_path / "bag").signals["speed"]) == [0.0, 1.0, 2.0, 3.0, 4.0]
    assert recorder.received == 10
    for node in (recorder, source):
        executor.remove_node(node)
        node.destroy_node()


def test_an_acknowledging_recorder_refuses_taps(ros_context, tmp_path: Path) -> None:
    recorder = Recorder(context=ros_context, parameter_overrides=overrides(
        output=str(tmp_path / "bag"), acknowledge=True, discovery_period=0.0))
    try:
        with pytest.raises(ParameterError, match="tap"):
            recorder.tap(topics.SPEED, "std_msgs/msg/Float64")
    finally:
        recorder.destroy_node()
