"""Progress of long work (recording, loops, identification, fits, sweeps): one type.

Long runs report on stderr, so that stdout stays the command's result (a table, JSON) and
a user sees the run is alive without a flood of lines. :class:`Progress` is the one
reporter, and it adapts to where stderr goes:

- on a terminal, a live bar (tqdm) with the count, the rate and the time left, redrawn in
  place; messages are printed above it;
- elsewhere (CI, a log file, a pipe), plain lines as before: a count prints a line at each
  tenth of the way, a message prints that line.

It is called with a count (a recording, a loop: the samples done of ``total``) or with a
message. Work whose messages each mark one unit done (a selection's candidates, a
compare's runs) announces how many are coming with :func:`expect`, and the bar counts
those messages. The library functions that report take a :data:`Report`, any callable of
one line: a :class:`Progress`, ``print``, a logger's method; :func:`expect` does nothing
to a reporter that cannot show a bar.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable
from typing import Any, TextIO, overload

__all__ = ["Progress", "Report", "expect"]

#: What a function that reports progress takes: called with one line per step.
Report = Callable[[str], None]


def expect(say: Report, total: int, what: str = "") -> None:
    """Tell ``say`` that the next ``total`` messages each mark one unit of ``what`` done.

    A :class:`Progress` on a terminal opens a bar for them (closing the previous one);
    any other reporter is left alone, so library code calls this whoever reports.
    """
    if isinstance(say, Progress):
        say.expect(total, what)


class Progress:
    """A live bar on a terminal, ``label: done/total (pct)`` lines at each tenth elsewhere.

    Args:
        label: what runs; prefixes every line (an empty label prints messages bare).
        total: the count at the end of the work (only for counting).
        steps: how many lines a count from 0 to ``total`` prints (not on a terminal).
        stream: where it reports (default: ``sys.stderr`` at each write, so a test's
            capture sees it); a bar only when it is a terminal.
        bar: force the bar on (``True``) or off (``False``); ``None`` asks the stream.
    """

    def __init__(self, label: str = "", total: int = 0, steps: int = 10, *,
                 stream: TextIO | None = None, bar: bool | None = None) -> None:
        self.label, self.total = label, total
        self._steps = steps
        self._stream = stream
        self._want_bar = bar
        self._every = max(total // steps, 1)
        self._next = self._every
        self._finished = False
        self._bar: Any = None  # a tqdm bar while one is open
        self._messages_count = False  # messages advance the bar (after expect)
        self._done = 0

    @property
    def stream(self) -> TextIO:
        """The stream reported to (stderr unless one was given)."""
        return self._stream if self._stream is not None else sys.stderr

    def live(self) -> bool:
        """Whether this reporter draws a bar: stderr is a terminal (or ``bar=True``)."""
        if self._want_bar is not None:
            return self._want_bar
        isatty = getattr(self.stream, "isatty", None)
        return bool(callable(isatty) and isatty())

    @overload
    def __call__(self, update: int) -> int: ...

    @overload
    def __call__(self, update: str) -> None: ...

    def __call__(self, update: int | str) -> int | None:
        """Report a message, or a count (the bar moves, or a line at each tenth).

        A count is returned, so a caller can use the reporter inline in an expression.
        """
        if isinstance(update, str):
            self._message(update)
            return None
        if isinstance(update, bool) or not isinstance(update, int):
            raise TypeError(f"progress takes a count (int) or a message (str), got {update!r}")
        done = update
        if self.live():
            bar = self._open(self.total, self.label)
            if done != bar.n:
                bar.update(done - bar.n)
            if done >= self.total:
                self.close()
            return done
        if done >= self._next or (done >= self.total and not self._finished):
            self._finished = done >= self.total
            self._write(f"{self.label}: {done}/{self.total} "
                        f"({100.0 * done / max(self.total, 1):.0f} %)")
            self._next = (done // self._every + 1) * self._every
        return done

    def expect(self, total: int, what: str = "") -> None:
        """The next ``total`` messages each mark one unit done (see :func:`expect`)."""
        if total < 0:
            raise ValueError(f"expect needs a count >= 0, got {total}")
        self.close()
        self._messages_count = True
        self._done = 0
        if self.live():
            self._open(total, what or self.label)

    def close(self) -> None:
        """Finish the open bar (if any); the next count or :meth:`expect` opens a new one."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None

    def _message(self, text: str) -> None:
        line = f"{self.label}: {text}" if self.label else text
        if self._bar is None:
            self._write(line)
        else:
            self._bar.write(line, file=self.stream)
        if self._messages_count:
            self._done += 1
            if self._bar is not None:
                self._bar.update(1)
                if self._bar.total is not None and self._bar.n >= self._bar.total:
                    self.close()
                    self._messages_count = False

    def _open(self, total: int, desc: str) -> Any:
        if self._bar is None:
            from tqdm import tqdm  # type: ignore[import-untyped]  # only on a terminal

            # A terminal that reports no width (a bare pty) would get an empty bar.
            sized = _columns(self.stream) > 0
            self._bar = tqdm(total=total or None, desc=desc or None, file=self.stream,
                             unit="", dynamic_ncols=sized, ncols=None if sized else 80,
                             mininterval=0.2, leave=True)
        return self._bar

    def _write(self, line: str) -> None:
        print(line, file=self.stream, flush=True)


def _columns(stream: TextIO) -> int:
    """The terminal's width in columns (0 when it reports none or is no terminal)."""
    try:
        return os.get_terminal_size(stream.fileno()).columns
    except (AttributeError, OSError, ValueError):
        return 0
