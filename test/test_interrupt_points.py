"""Safe points for Ctrl-C (diesel_ros.interrupt): explicit, whatever file the code is in."""

from __future__ import annotations

import os
import signal
import time

import pytest

from diesel_ros import interrupt


def test_a_safe_point_raises_once_per_request_and_never_unasked() -> None:
    interrupt.safe_point()  # nothing pending: returns
    interrupt.request_stop()
    assert interrupt.stop_pending()
    with pytest.raises(KeyboardInterrupt):
        interrupt.safe_point()
    assert not interrupt.stop_pending()
    interrupt.safe_point()  # acted on: does not raise again


def test_the_guard_raises_at_any_safe_point_at_once() -> None:
    """This test's own loop is a safe point because it says so, not because of its path."""
    from diesel_ros.cli._run import SafeInterrupt

    with pytest.raises(KeyboardInterrupt), SafeInterrupt() as guard:
        os.kill(os.getpid(), signal.SIGINT)
        sent = time.monotonic()
        while time.monotonic() - sent < 10.0:
            interrupt.safe_point()
    assert time.monotonic() - sent < 1.0 and guard.requested == signal.SIGINT
    assert not interrupt.stop_pending()  # acted on; the fallback alarm was disarmed
    remaining = signal.getitimer(signal.ITIMER_REAL)[0]  # an outer alarm (pytest's) is back
    assert not 0.0 < remaining <= 3.0  # but not our 3 s fallback


def test_a_stop_left_over_when_the_guard_ends_is_dropped() -> None:
    from diesel_ros.cli._run import SafeInterrupt

    with SafeInterrupt():
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(0.01)  # the handler runs; no safe point follows
    assert not interrupt.stop_pending()
    interrupt.safe_point()  # a later run is not interrupted by it
