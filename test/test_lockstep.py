"""The recorder's per-sample acknowledgment, without ROS (diesel_ros.lockstep.SampleAck)."""

from __future__ import annotations

from diesel_ros.lockstep import ArrivalSamples, SampleAck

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


def test_what_a_pending_sample_still_misses_is_named() -> None:
    """The recorder polls only while a topic no wake brings is missing (recorder_take.py)."""
    ack, sent = _ack()
    assert not ack.pending and ack.missing == frozenset()  # no /clock yet
    ack.clock(1000, 0)
    assert ack.pending and ack.missing == set(TOPICS)
    ack.message("/engine/speed", 1001)
    ack.message("/engine/opacity", 999)  # older than the clock: not of this sample
    assert ack.missing == {"/engine/opacity", "/engine/pump_position"}
    ack.message("/engine/opacity", 1002)
    ack.message("/engine/pump_position", 1003)
    assert sent == [0] and not ack.pending and ack.missing == frozenset()
    ack.message("/engine/speed", 2001)  # ahead of the next clock: counts for it
    ack.clock(2000, 100_000_000)
    assert ack.missing == {"/engine/opacity", "/engine/pump_position"}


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


def _arrival(hold: bool = True) -> tuple[ArrivalSamples, list[tuple[str, int]], list[int]]:
    written: list[tuple[str, int]] = []
    sent: list[int] = []
    samples = ArrivalSamples(lambda topic, ns, _data: written.append((topic, ns)),
                             lambda: -7, sent.append, TOPICS[:2], hold_repeats=hold)
    return samples, written, sent


def test_arrival_stamps_with_the_newest_clock_and_acks_a_complete_sample() -> None:
    samples, written, sent = _arrival()
    samples.message("/engine/speed", b"")  # before any /clock: the node's clock
    samples.clock(0)
    samples.message("/engine/opacity", b"")
    assert sent == []
    samples.message("/engine/pump_position", b"")  # recorded, not needed for the ack
    samples.message("/engine/speed", b"")
    assert sent == [0] and samples.acked == 0
    samples.clock(100)
    samples.message("/engine/speed", b"")
    samples.message("/engine/opacity", b"")
    assert written == [("/engine/speed", -7), ("/engine/opacity", 0),
                       ("/engine/pump_position", 0), ("/engine/speed", 0),
                       ("/engine/speed", 100), ("/engine/opacity", 100)]
    assert sent == [0, 100]


def test_a_message_that_overtakes_its_clock_waits_for_it() -> None:
    samples, written, sent = _arrival()
    samples.clock(0)
    samples.message("/engine/speed", b"")
    samples.message("/engine/opacity", b"")
    samples.message("/engine/speed", b"k1")  # sample 1's, ahead of /clock 100
    assert samples.held == 1 and written[-1] == ("/engine/opacity", 0)
    samples.clock(100)
    assert samples.held == 0 and written[-1] == ("/engine/speed", 100)
    samples.message("/engine/opacity", b"")
    assert sent == [0, 100]


def test_a_repeated_clock_restarts_its_sample_and_an_old_one_is_ignored() -> None:
    samples, written, sent = _arrival()
    samples.clock(0)
    samples.message("/engine/speed", b"")
    samples.clock(0)  # sample 0 re-sent before the driver answered
    samples.message("/engine/speed", b"")
    assert written == [("/engine/speed", 0), ("/engine/speed", 0)] and samples.held == 0
    samples.message("/engine/opacity", b"")
    samples.clock(100)
    samples.clock(0)  # late: ignored
    samples.message("/engine/speed", b"")
    assert written[-1] == ("/engine/speed", 100) and sent == [0]


def test_without_holding_a_repeat_is_written_and_flush_writes_what_is_held() -> None:
    samples, written, _ = _arrival(hold=False)
    samples.clock(0)
    samples.message("/engine/speed", b"")
    samples.message("/engine/speed", b"")
    assert written == [("/engine/speed", 0)] * 2
    held, written2, _ = _arrival()
    held.clock(0)
    held.message("/engine/speed", b"")
    held.message("/engine/speed", b"")
    held.flush()
    assert written2 == [("/engine/speed", 0)] * 2 and held.held == 0
