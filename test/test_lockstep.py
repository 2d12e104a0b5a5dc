"""The recorder's per-sample acknowledgment, without ROS (diesel_ros.lockstep.SampleAck)."""

from __future__ import annotations

from diesel_ros.lockstep import SampleAck

TOPICS = ("/engine/speed", "/engine/opacity", "/engine/pump_position")


def _ack() -> tuple[SampleAck, list[int]]:
    sent: list[int] = []
    return SampleAck(sent.append, TOPICS), sent


def test_a_sample_is_acked_once_every_topic_of_it_arrived_in_any_order() -> None:
    ack, sent = _ack()
    ack.clock(source_ns=1000, sim_ns=0)
    ack.message("/engine/opacity", 1003)
    ack.message("/engine/pump_position", 1005)
    assert sent == []  # speed of sample 0 still missing
    ack.message("/other/topic", 1006)  # not acknowledged: ignored
    ack.message("/engine/speed", 1002)
    assert sent == [0] and ack.acked == 0
    ack.message("/engine/speed", 1004)  # a repeat acks nothing new
    assert sent == [0]


def test_messages_before_the_clock_of_a_sample_do_not_count_for_it() -> None:
    ack, sent = _ack()
    ack.clock(1000, 0)
    for t in TOPICS:
        ack.message(t, 1001)
    ack.clock(2000, 100_000_000)  # sample 1 at 0.1 s
    ack.message("/engine/speed", 1500)  # sent before /clock 1: still sample 0's
    ack.message("/engine/opacity", 2001)
    ack.message("/engine/pump_position", 2002)
    assert sent == [0]
    ack.message("/engine/speed", 2003)
    assert sent == [0, 100_000_000]


def test_a_late_repeat_of_an_older_clock_is_ignored() -> None:
    ack, sent = _ack()
    ack.clock(2000, 100_000_000)
    ack.clock(1000, 0)  # a re-sent sample 0 arriving late
    for t in TOPICS:
        ack.message(t, 2001)
    assert sent == [100_000_000]
