"""Progress of long work (recording, loops, identification, fits, sweeps): one type.

Long runs report on stderr, so that stdout stays the command's result (a table, JSON) and
a user sees the run is alive without a flood of lines. :class:`Progress` is the one
reporter: called with a count it prints a line at each tenth of the way (a recording, a
loop), called with a message it prints that line (a selection's candidates, whose number
is not known up front). The library functions that report take a :data:`Report`, any
callable of one line: a :class:`Progress`, ``print``, a logger's method.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import overload

__all__ = ["Progress", "Report"]

#: What a function that reports progress takes: called with one line per step.
Report = Callable[[str], None]


class Progress:
    """Reports ``label: done/total (pct)`` at each tenth of the way, or ``label: message``.

    Args:
        label: what runs; prefixes every line (an empty label prints messages bare).
        total: the count at the end of the work (only for counting).
        steps: how many lines a count from 0 to ``total`` prints.
    """

    def __init__(self, label: str = "", total: int = 0, steps: int = 10) -> None:
        self.label, self.total = label, total
        self._every = max(total // steps, 1)
        self._next = self._every
        self._finished = False

    @overload
    def __call__(self, update: int) -> int: ...

    @overload
    def __call__(self, update: str) -> None: ...

    def __call__(self, update: int | str) -> int | None:
        """Print a message, or a count that crossed the next tenth (or is the end).

        A count is returned, so a caller can use the reporter inline in an expression.
        """
        if isinstance(update, str):
            self._write(f"{self.label}: {update}" if self.label else update)
            return None
        done = update
        if done >= self._next or (done >= self.total and not self._finished):
            self._finished = done >= self.total
            self._write(f"{self.label}: {done}/{self.total} "
                        f"({100.0 * done / max(self.total, 1):.0f} %)")
            self._next = (done // self._every + 1) * self._every
        return done

    @staticmethod
    def _write(line: str) -> None:
        print(line, file=sys.stderr, flush=True)
