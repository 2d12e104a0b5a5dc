"""Fuzzing every parser of user input with hypothesis: profiles, per-case limits, mutations.

Two hypothesis profiles, chosen by ``DIESEL_FUZZ`` (``ci`` unless set):

- ``ci``: what ``make test`` runs, a fixed few hundred cases in all, derandomized (the
  same cases every run, so a red CI is reproducible and never flaky);
- ``fuzz``: what ``make fuzz`` runs, many more cases per test, random, each run new
  ground (hypothesis' example database under ``.hypothesis/`` replays past failures).

Each test's ``max_examples`` in the ``ci`` profile is scaled by its own weight
(:func:`examples`), because a case of the CSV reader costs microseconds and one of a node
start costs tens of milliseconds. Every case runs under :func:`case_limits`, so a parser
that hangs or asks for gigabytes fails its case instead of the whole run; hypothesis' own
deadline is off, since this shared 2-core machine makes wall-clock deadlines flaky.
"""

from __future__ import annotations

import copy
import os
import resource
import signal
import time
import traceback
from collections.abc import Iterator
from contextlib import contextmanager
from types import FrameType
from typing import Any

from hypothesis import HealthCheck, settings
from hypothesis import strategies as st

#: ``make fuzz`` runs each test with this many times its CI number of cases.
FUZZ_FACTOR = 15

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


def _data_bytes() -> int:
    """The process's data segment now (VmData: what RLIMIT_DATA counts), in bytes."""
    with open("/proc/self/status") as status:
        for line in status:
            if line.startswith("VmData:"):
                return int(line.split()[1]) * 1024
    return 0


@contextmanager
def case_limits(seconds: float = 10.0, memory: int = 4 << 30) -> Iterator[None]:
    """Run one case under a time and a memory limit.

    Time: :class:`CaseTimeoutError` in the main thread past ``seconds`` (SIGALRM, as
    pytest-timeout's signal method also uses: its handler and the time left on its timer
    are put back afterwards, so the per-test timeout keeps running). Memory: RLIMIT_DATA
    at what the process holds plus ``memory`` bytes, so a parser that asks for gigabytes
    fails its case with a MemoryError instead of the machine's OOM killer ending the run
    (it did, once: a model file's ``hidden: 1e9``, docs/FAULTS.md).
    """
    def _expired(_signum: int, _frame: FrameType | None) -> None:
        raise CaseTimeoutError(f"case ran past its {seconds} s limit")

    soft, hard = resource.getrlimit(resource.RLIMIT_DATA)
    cap = _data_bytes() + memory
    if hard != resource.RLIM_INFINITY:
        cap = min(cap, hard)
    resource.setrlimit(resource.RLIMIT_DATA, (cap, hard))
    previous = signal.signal(signal.SIGALRM, _expired)
    left, interval = signal.setitimer(signal.ITIMER_REAL, seconds)
    start = time.monotonic()
    try:
        yield
    except CaseTimeoutError as exc:
        # Raised again from here: pytest cannot format the traceback of an exception raised
        # by a signal handler inside some C-level frames (their line number is None, an
        # INTERNALERROR), so the message names the innermost frame instead.
        where = traceback.extract_tb(exc.__traceback__)[-2:][0]
        raise CaseTimeoutError(
            f"{exc} (in {where.name}, {where.filename}:{where.lineno})") from None
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
        resource.setrlimit(resource.RLIMIT_DATA, (soft, hard))
        if left > 0:
            signal.setitimer(signal.ITIMER_REAL,
                             max(left - (time.monotonic() - start), 1e-3), interval)


# -- mutations ---------------------------------------------------------------------------
#: JSON values a hand edit or a damaged file may leave where a number, list or object was.
JSON_VALUES = st.recursive(
    st.one_of(st.none(), st.booleans(), st.integers(-2**70, 2**70),
              st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=6),
              st.sampled_from([0, -1, 1, 2, 10**9, 10**18, 1e300, -0.0, "", "nan", "²"])),
    lambda inner: st.one_of(st.lists(inner, max_size=3),
                            st.dictionaries(st.text(max_size=4), inner, max_size=3)),
    max_leaves=6)


def _paths(doc: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    """Every key path of a JSON document (dict keys and list indices), the root excluded."""
    out: list[tuple[Any, ...]] = []
    items = (doc.items() if isinstance(doc, dict)
             else enumerate(doc) if isinstance(doc, list) else ())
    for key, value in items:
        out.append((*prefix, key))
        out.extend(_paths(value, (*prefix, key)))
    return out


@st.composite
def mutated_json(draw: st.DrawFn, doc: dict[str, Any]) -> Any:
    """``doc`` after one to three edits: a value replaced, a key deleted or renamed."""
    doc = copy.deepcopy(doc)
    for _ in range(draw(st.integers(1, 3))):
        paths = _paths(doc)
        if not paths:
            break
        path = draw(st.sampled_from(paths))
        parent = doc
        for key in path[:-1]:
            parent = parent[key]
        how = draw(st.sampled_from(["replace", "replace", "delete", "rename"]))
        if how == "replace":
            parent[path[-1]] = draw(JSON_VALUES)
        elif how == "delete":
            del parent[path[-1]]
        elif isinstance(parent, dict):
            parent[draw(st.text(max_size=4))] = parent.pop(path[-1])
    return doc


@st.composite
def mutated_bytes(draw: st.DrawFn, data: bytes, head: int | None = None) -> bytes:
    """``data`` with bytes flipped, inserted or deleted, or cut short.

    ``head`` (when given) draws most positions from the first ``head`` bytes, where a
    file's header lies and most checks are.
    """
    buf = bytearray(data)
    if draw(st.integers(0, 4)) == 0:
        return bytes(buf[: draw(st.integers(0, max(len(buf) - 1, 0)))])
    for _ in range(draw(st.integers(1, 4))):
        top = len(buf) if head is None or draw(st.booleans()) else min(head, len(buf))
        if top == 0:
            break
        at = draw(st.integers(0, top - 1))
        how = draw(st.sampled_from(["flip", "set", "insert", "delete"]))
        if how == "flip":
            buf[at] ^= 1 << draw(st.integers(0, 7))
        elif how == "set":
            buf[at] = draw(st.sampled_from([0x00, 0xFF, 0x7F, 0x80, ord("9"), ord('"')]))
        elif how == "insert":
            buf[at:at] = draw(st.binary(min_size=1, max_size=8))
        else:
            del buf[at: at + draw(st.integers(1, 16))]
    return bytes(buf)
