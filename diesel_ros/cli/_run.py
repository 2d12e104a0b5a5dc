"""What every sub-command shares: one line and exit code 2 for errors a user can fix."""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import TypeVar

T = TypeVar("T")


class CommandError(Exception):
    """A problem the user can fix (bad argument, missing file): one line, exit 2."""


def user_errors() -> tuple[type[BaseException], ...]:
    """The error families of the core that mean bad input rather than a bug."""
    from diesel_ros.bag import BagError
    from diesel_ros.control.errors import ControlError
    from diesel_ros.engine import EngineError
    from diesel_ros.identification import IdentificationError
    from diesel_ros.nodes.parameters import ParameterError
    from diesel_ros.signals import ExcitationError, ProfileError
    from diesel_ros.system.session import SessionTimeoutError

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
