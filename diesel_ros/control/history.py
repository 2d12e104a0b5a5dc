"""A short history of every signal the controller and its direct model look back on.

At sample k the controller knows the measured outputs up to k and the commands it sent
up to k-1 (T(k) is what it is about to compute). ``SignalHistory`` keeps exactly that,
indexed by absolute sample number, so a regressor such as ``T(t - nk - j)`` is built by
arithmetic on sample numbers instead of by counting positions in several buffers.
Before the first real sample, the first value pushed stands for all earlier ones (the
engine is assumed at rest at its first operating point): regressors are then defined
from the very first sample on.
"""

from __future__ import annotations

from collections import deque

import numpy as np

#: Signals the controller records, as named in :mod:`diesel_ros.topics`.
SIGNALS: tuple[str, ...] = ("pump_position", "speed", "intake_pressure", "airflow", "opacity")


class SignalHistory:
    """Ring buffers of the last ``depth`` values of each signal, by absolute sample.

    ``latest(name)`` is the last sample number pushed for ``name``; ``value(name, t)``
    returns the value at sample ``t``, or the oldest value kept for earlier samples (the
    first-ever value until ``depth`` samples have been pushed).

    Args:
        depth: values kept per signal (>= 1).
        signals: the signal names that can be pushed.
    """

    def __init__(self, depth: int, signals: tuple[str, ...] = SIGNALS):
        if depth < 1:
            raise ValueError("depth must be >= 1")
        self.depth = depth
        self._buf: dict[str, deque[float]] = {s: deque(maxlen=depth) for s in signals}
        self._last: dict[str, int] = {}

    def push(self, name: str, t: int, value: float) -> None:
        """Record ``value`` of ``name`` at sample ``t`` (samples must come in order)."""
        last = self._last.get(name)
        if last is not None and t != last + 1:
            raise ValueError(f"{name}: sample {t} pushed after {last}")
        self._buf[name].append(value)
        self._last[name] = t

    def has(self, name: str) -> bool:
        """Whether any value of ``name`` was pushed."""
        return name in self._last

    def latest(self, name: str) -> int:
        """Sample number of the newest value of ``name``."""
        return self._last[name]

    def value(self, name: str, t: int) -> float:
        """Value of ``name`` at sample ``t`` <= latest; older than kept -> oldest kept."""
        buf = self._buf[name]
        back = self._last[name] - t
        if back < 0:
            raise IndexError(f"{name}: sample {t} is in the future (latest {self._last[name]})")
        return buf[-1 - back] if back < len(buf) else buf[0]

    def buffer(self, name: str) -> deque[float]:
        """The raw ring buffer of ``name``, newest last (for hot loops that index it)."""
        return self._buf[name]

    def window(self, name: str, newest: int, count: int) -> np.ndarray:
        """Values at samples newest, newest-1, ..., newest-count+1 (newest first)."""
        return np.array([self.value(name, newest - j) for j in range(count)])

    def clear(self) -> None:
        """Forget everything (a new run)."""
        for buf in self._buf.values():
            buf.clear()
        self._last.clear()
