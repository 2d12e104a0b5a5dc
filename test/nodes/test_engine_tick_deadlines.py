"""The realtime engine reads each tick's deadline from its timer (:class:`TickDeadlines`).

Driven by a fake of rcl's timer and a fake clock, no real time: rcl runs each call a
little after its deadline and the Python callback begins a little after that, as an
executor does. One tick that rcl runs just before the next grid point but whose callback
begins just after it is an overrun, and the ticks after it are on time again; so are the
ticks after a call so late that rcl skips two periods.
"""

from __future__ import annotations

import pytest

from diesel_ros.nodes.engine import TickDeadlines

PERIOD_NS = 10_000_000  # 100 Hz
RCL_DELAY_NS = 300_000  # the executor wakes and rcl runs the call 0.3 ms after its deadline
CALLBACK_DELAY_NS = 200_000  # the Python callback begins 0.2 ms after rcl ran the call


class _Clock:
    """Monotonic time in whole ns, moved by hand."""

    def __init__(self) -> None:
        self.ns = 5_000_000_000

    def __call__(self) -> float:
        return self.ns * 1e-9


class _RclTimer:
    """A timer as rcl/src/rcl/timer.c (``rcl_timer_call_with_info``) runs it.

    A call moves the next call on by one period; when that is not after the moment of the
    call, on to the first point of the grid after it (the missed calls skipped, the phase
    kept).
    """

    def __init__(self, clock: _Clock) -> None:
        self.clock = clock
        self.next_call = clock.ns + PERIOD_NS

    def call(self) -> int:
        """Run the due call now; its deadline (rcl's expected call time)."""
        now, expected = self.clock.ns, self.next_call
        self.next_call += PERIOD_NS
        if self.next_call <= now:
            self.next_call += (1 + (now - self.next_call) // PERIOD_NS) * PERIOD_NS
        return expected

    def time_until_next_call(self) -> int:
        return self.next_call - self.clock.ns


def _run(ticks: list[int]) -> tuple[TickDeadlines, list[int]]:
    """One tick per entry, rcl running it that many ns after its deadline.

    Returns the bookkeeping and each tick's true lateness (callback start - deadline, ns).
    """
    clock = _Clock()
    deadlines = TickDeadlines(PERIOD_NS * 1e-9, clock=clock)
    timer = _RclTimer(clock)
    deadlines.start(timer.time_until_next_call)
    truth = []
    for rcl_late in ticks:
        clock.ns = timer.next_call + rcl_late
        expected = timer.call()
        clock.ns += CALLBACK_DELAY_NS
        truth.append(clock.ns - expected)
        deadlines.on_tick()
        clock.ns += 1_000_000  # the tick's own work, 1 ms
    return deadlines, truth


def test_on_time_ticks_read_their_small_lateness() -> None:
    deadlines, truth = _run([RCL_DELAY_NS] * 20)
    assert list(deadlines.lateness) == pytest.approx([t * 1e-9 for t in truth], abs=1e-9)
    assert deadlines.overruns == 0
    assert max(deadlines.lateness) < 1e-3


@pytest.mark.parametrize(("before", "rcl_late", "late_tick"), [
    # rcl runs tick 5 9.9 ms late (no period missed by its reading) and its callback
    # begins 10.1 ms late (an overrun by the node's): the old rule then read -9.5 ms
    (5, 9_900_000, 10.1e-3),
    # rcl skips the two missed calls and keeps its phase; so does the bookkeeping
    (3, 25_000_000, 25.2e-3),
])
def test_after_a_late_tick_the_ticks_are_on_time_again(before: int, rcl_late: int,
                                                        late_tick: float) -> None:
    """One late tick is one overrun; the ticks after it read 0.5 ms again, as the timer."""
    deadlines, truth = _run([RCL_DELAY_NS] * before + [rcl_late] + [RCL_DELAY_NS] * 10)
    lateness = list(deadlines.lateness)
    assert lateness == pytest.approx([t * 1e-9 for t in truth], abs=1e-9)
    assert lateness[before] == pytest.approx(late_tick, abs=1e-9)
    assert deadlines.overruns == 1
    assert lateness[before + 1:] == pytest.approx([0.5e-3] * 10, abs=1e-9)


def test_a_tick_before_start_is_refused() -> None:
    with pytest.raises(RuntimeError, match="start"):
        TickDeadlines(0.01).on_tick()
