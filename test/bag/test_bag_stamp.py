"""PublicationStamper: each message gets the /clock value published just before it."""

from __future__ import annotations

from diesel_ros.bag.stamp import PublicationStamper

TS = 100


def _stamper() -> tuple[PublicationStamper[str], list[tuple[str, int, bytes]]]:
    out: list[tuple[str, int, bytes]] = []
    stamper: PublicationStamper[str] = PublicationStamper(
        lambda key, t, data: out.append((key, t, data)), lambda: -1
    )
    return stamper, out


def test_messages_wait_for_the_next_clock_then_come_out_in_publication_order() -> None:
    stamper, out = _stamper()
    stamper.clock(1000, 0)
    stamper.message("pump", 1030, b"p0")  # taken before speed, published after it
    stamper.message("speed", 1010, b"s0")
    assert out == []
    stamper.clock(2000, TS)
    assert out == [("speed", 0, b"s0"), ("pump", 0, b"p0")]


def test_a_lagging_recorder_still_stamps_the_right_sample() -> None:
    # /clock k+1 is taken before the last message of sample k: the executor's order.
    stamper, out = _stamper()
    stamper.clock(1000, 0)
    stamper.clock(2000, TS)
    stamper.clock(3000, 2 * TS)
    stamper.message("speed", 1500, b"s0")
    stamper.message("speed", 2500, b"s1")
    stamper.message("speed", 3500, b"s2")
    assert out == [("speed", 0, b"s0"), ("speed", TS, b"s1")]
    stamper.flush()
    assert out[-1] == ("speed", 2 * TS, b"s2")


def test_a_clock_arriving_out_of_order_is_placed_by_source_time() -> None:
    stamper, out = _stamper()
    stamper.clock(1000, 0)
    stamper.clock(3000, 2 * TS)
    stamper.clock(2000, TS)
    stamper.message("speed", 2100, b"s1")
    assert out == [("speed", TS, b"s1")]


def test_messages_before_the_first_clock_are_counted_not_guessed() -> None:
    stamper, out = _stamper()
    stamper.message("speed", 500, b"early")
    stamper.clock(1000, 0)
    assert out == [] and stamper.unplaced == 1


def test_without_any_clock_the_fallback_stamps_them() -> None:
    out: list[tuple[str, int, bytes]] = []
    stamper: PublicationStamper[str] = PublicationStamper(
        lambda key, t, data: out.append((key, t, data)), lambda: 42, max_pending=3
    )
    for i in range(4):
        stamper.message("speed", i, b"x")
    assert not stamper.has_clock
    assert [t for _, t, _ in out] == [42] * 4
