"""Progress lines for long work (recording, loops, identification, sweeps).

Long runs report on stderr, so that stdout stays the command's result (a table, JSON) and
a user sees the run is alive without a flood of lines: one line at each tenth of the way.
"""

from __future__ import annotations

import sys

__all__ = ["Progress"]


class Progress:
    """Reports ``label: done/total (pct)`` on stderr at each tenth of the way."""

    def __init__(self, label: str, total: int, steps: int = 10) -> None:
        self.label, self.total = label, total
        self._every = max(total // steps, 1)
        self._next = self._every
        self._finished = False

    def __call__(self, done: int) -> int:
        """Report ``done`` if it crossed the next tenth (or is the end); return it.

        Returning ``done`` lets a caller use the reporter inline, in an expression.
        """
        if done >= self._next or (done >= self.total and not self._finished):
            self._finished = done >= self.total
            print(f"{self.label}: {done}/{self.total} ({100.0 * done / max(self.total, 1):.0f} %)",
                  file=sys.stderr, flush=True)
            self._next = (done // self._every + 1) * self._every
        return done
