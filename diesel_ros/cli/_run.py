"""What the in-process commands share: lockstep runs of real nodes, and clean errors."""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import TypeVar

from diesel_ros.nodes.session import LocalSession

T = TypeVar("T")


class CommandError(Exception):
    """A problem the user can fix (bad argument, missing file): one line, exit 2."""


def user_errors() -> tuple[type[BaseException], ...]:
    """The error families of the core that mean bad input rather than a bug."""
    from diesel_ros.bag import BagError
    from diesel_ros.control.errors import ControlError
    from diesel_ros.engine import EngineError
    from diesel_ros.identification import IdentificationError
    from diesel_ros.nodes._common import ParameterError
    from diesel_ros.nodes.session import SessionTimeoutError
    from diesel_ros.signals import ExcitationError, ProfileError

    return (CommandError, BagError, ControlError, EngineError, IdentificationError,
            ParameterError, SessionTimeoutError, ExcitationError, ProfileError, OSError)


def guarded(handler: Callable[[T], int]) -> Callable[[T], int]:
    """Wrap a sub-command: user errors print ``error: ...`` and exit 2, no traceback."""

    def run(args: T) -> int:
        try:
            return handler(args)
        except user_errors() as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2

    return run


def drain(session: LocalSession, rounds: int = 50) -> None:
    """Serve what is still queued (the recorder's last messages) before closing."""
    for _ in range(rounds):
        session.executor.spin_once(timeout_sec=0.0)


class Progress:
    """Reports ``label: done/total (pct)`` on stderr at each tenth of the way."""

    def __init__(self, label: str, total: int, steps: int = 10) -> None:
        self.label, self.total = label, total
        self._every = max(total // steps, 1)
        self._next = self._every
        self._finished = False

    def __call__(self, done: int) -> int:
        if done >= self._next or (done >= self.total and not self._finished):
            self._finished = done >= self.total
            print(f"{self.label}: {done}/{self.total} ({100.0 * done / max(self.total, 1):.0f} %)",
                  file=sys.stderr, flush=True)
            self._next = (done // self._every + 1) * self._every
        return done
