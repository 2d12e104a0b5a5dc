"""The recorder's executor-free readers: a sample taken in one go, exact stamps, the ack.

Within one process FastDDS delivers before ``publish`` returns, so the sample's outputs
are in the readers when /clock's callback runs; the second test holds the outputs back,
as an engine in another process would, and the recorder must poll, wake on every
acknowledged topic from then on, and still acknowledge only the whole sample.
"""

from __future__ import annotations

from pathlib import Path

from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64, Int64
from test_recorder import ORDER, TS_NS, _run, _start, value

from diesel_ros import topics
from diesel_ros.bag import iter_raw, read_signals
from diesel_ros.nodes.qos import SAMPLE_QOS


def test_events_executor_stamps_by_publication_in_bursts(ros_context, spin, tmp_path) -> None:
    from rclpy.experimental import EventsExecutor

    executor = EventsExecutor(context=ros_context)
    try:
        recorder, engine = _start(executor, spin, ros_context, tmp_path / "bag")
        assert recorder._readers is not None and recorder._readers.wake_topics == (topics.CLOCK,)
        _run(executor, spin, recorder, engine, 60, burst=20)  # 20 samples queue up per drain
        recorder.close()
        signals = read_signals(tmp_path / "bag")  # raises unless each sample is on k*Ts
        assert signals.n_samples == 60
        got = [m.log_time_ns for m in iter_raw(tmp_path / "bag", [topics.SPEED])]
        assert got == [k * TS_NS for k in range(60)]
    finally:
        for node in list(executor.get_nodes()):
            executor.remove_node(node)
            node.destroy_node()
        executor.shutdown()


def _clock(k: int) -> Clock:
    stamp = Clock()
    stamp.clock.sec, stamp.clock.nanosec = divmod(k * TS_NS, 1_000_000_000)
    return stamp


def test_outputs_after_their_clock_are_polled_for_then_woken_on(
    executor, spin, ros_context, tmp_path: Path
) -> None:
    recorder, engine = _start(executor, spin, ros_context, tmp_path / "bag", acknowledge=True,
                              ack_topics=list(ORDER), take_retry=0.001)
    acks: list[int] = []
    engine.node.create_subscription(Int64, topics.RECORDER_ACK,
                                    lambda m: acks.append(m.data), SAMPLE_QOS)
    readers = recorder._readers
    assert readers is not None and set(readers.wake_topics) == {topics.CLOCK,
                                                                 topics.PUMP_POSITION}
    for k in range(3):
        engine.clock.publish(_clock(k))  # the sample's clock alone, its outputs still away
        assert spin(executor, lambda: readers.retries > 0, timeout=5.0)
        assert not spin(executor, lambda k=k: k * TS_NS in acks, timeout=0.05)
        for i, pub in enumerate(engine.pubs):
            pub.publish(Float64(data=value(k, i)))
        assert spin(executor, lambda k=k: k * TS_NS in acks, timeout=5.0)
    assert set(readers.wake_topics) == {topics.CLOCK, *ORDER}  # woken per message since
    recorder.close()
    assert read_signals(tmp_path / "bag").n_samples == 3


def test_per_message_callbacks_remain_for_the_single_threaded_executor(
    executor, spin, ros_context, tmp_path: Path
) -> None:
    recorder, engine = _start(executor, spin, ros_context, tmp_path / "bag", batch_take=False)
    assert recorder._readers is None
    _run(executor, spin, recorder, engine, 30, burst=10)
    recorder.close()
    assert read_signals(tmp_path / "bag").n_samples == 30


def test_nothing_is_lost_at_close_after_the_last_wake(
    executor, spin, ros_context, tmp_path: Path
) -> None:
    recorder, engine = _start(executor, spin, ros_context, tmp_path / "bag",
                              discovery_period=0.0)
    engine.publish(0)
    assert spin(executor, lambda: recorder.received == len(ORDER))
    for i, pub in enumerate(engine.pubs):  # after the last /clock: no wake takes these
        pub.publish(Float64(data=value(1, i)))
    recorder.close()
    counts: dict[str, int] = {}
    for message in iter_raw(tmp_path / "bag"):
        counts[message.topic] = counts.get(message.topic, 0) + 1
    assert counts == dict.fromkeys(ORDER, 2)


def test_recorder_keeps_sim_time_from_clock_not_a_time_source(
    executor, spin, ros_context, tmp_path: Path
) -> None:
    recorder, engine = _start(executor, spin, ros_context, tmp_path / "bag")
    assert recorder.get_parameter("use_sim_time").value is False  # no second /clock reader
    assert recorder._now_ns() == 0  # what a sim-time clock reads before any /clock
    engine.publish(7)
    assert spin(executor, lambda: recorder.received == len(ORDER))
    assert recorder._now_ns() == 7 * TS_NS
    recorder.close()
