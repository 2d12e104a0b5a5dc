"""Fuzzing every parser of user input with hypothesis: profiles, time limit, the oracle.

Two hypothesis profiles, chosen by ``DIESEL_FUZZ`` (``ci`` unless set):

- ``ci``: what ``make test`` runs, a fixed few hundred cases in all, derandomized (the
  same cases every run, so a red CI is reproducible and never flaky);
- ``fuzz``: what ``make fuzz`` runs, many more cases per test, random, each run new
  ground (hypothesis' example database under ``.hypothesis/`` replays past failures).

Each test's ``max_examples`` in the ``ci`` profile is scaled by its own weight
(:func:`examples`), because a case of the CSV reader costs microseconds and one of a node
start costs tens of milliseconds. Every case runs under :func:`case_time_limit`, so a
parser that hangs fails its case instead of the whole suite; hypothesis' own deadline is
off, since this shared 2-core machine makes wall-clock deadlines flaky.
"""

from __future__ import annotations

import os
import signal
import time
from collections.abc import Iterator
from contextlib import contextmanager
from types import FrameType

from hypothesis import HealthCheck, settings

#: ``make fuzz`` runs each test with this many times its CI number of cases.
FUZZ_FACTOR = 25

_COMMON = {"deadline": None, "print_blob": True,
           "suppress_health_check": [HealthCheck.too_slow, HealthCheck.data_too_large,
                                     HealthCheck.function_scoped_fixture]}
settings.register_profile("ci", derandomize=True, database=None, **_COMMON)
settings.register_profile("fuzz", **_COMMON)
PROFILE = os.environ.get("DIESEL_FUZZ", "ci")
if PROFILE not in ("ci", "fuzz"):
    raise RuntimeError(f"DIESEL_FUZZ must be ci or fuzz, got {PROFILE!r}")
settings.load_profile(PROFILE)


def examples(ci: int) -> settings:
    """Settings with ``ci`` cases under the ``ci`` profile, FUZZ_FACTOR times more in ``fuzz``."""
    return settings(max_examples=ci * (FUZZ_FACTOR if PROFILE == "fuzz" else 1))


class CaseTimeoutError(Exception):
    """A generated case ran past its time limit: the parser hangs (or nearly) on it."""


@contextmanager
def case_time_limit(seconds: float = 10.0) -> Iterator[None]:
    """Raise :class:`CaseTimeoutError` in the main thread if the block runs past ``seconds``.

    SIGALRM, as pytest-timeout's signal method also uses: its handler and the time left
    on its timer are put back afterwards, so the per-test timeout keeps running.
    """
    def _expired(_signum: int, _frame: FrameType | None) -> None:
        raise CaseTimeoutError(f"case ran past its {seconds} s limit")

    previous = signal.signal(signal.SIGALRM, _expired)
    left, interval = signal.setitimer(signal.ITIMER_REAL, seconds)
    start = time.monotonic()
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
        if left > 0:
            signal.setitimer(signal.ITIMER_REAL,
                             max(left - (time.monotonic() - start), 1e-3), interval)
