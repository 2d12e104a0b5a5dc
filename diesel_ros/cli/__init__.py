"""The ``diesel-ros`` command: record, identify, sweep, demo, loop and bag tools.

Each sub-command lives in its own module with ``register(subparsers)``; handlers return
an exit code. Errors a user can act on print one line on stderr and exit 2.
"""

from __future__ import annotations

import argparse
import importlib
import signal
import sys

__all__ = ["main"]

_COMMANDS = ("record", "identify", "sweep", "compare", "pretrain", "demo", "loop", "bag",
             "fit", "simulate")


def build_parser() -> argparse.ArgumentParser:
    """The ``diesel-ros`` parser with one sub-command per module of this package.

    A sub-command module that does not exist yet is skipped rather than breaking the
    whole command; any other import error is a bug and propagates.
    """
    parser = argparse.ArgumentParser(
        prog="diesel-ros",
        description="Neural modelling and control of a Diesel engine (ROS 2).",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in _COMMANDS:
        try:
            module = importlib.import_module(f"diesel_ros.cli.{name}")
        except ModuleNotFoundError as exc:
            if exc.name and exc.name.startswith("diesel_ros.cli"):
                continue  # a sub-command not built yet
            raise
        module.register(sub)
    return parser


def _interrupt(_signum: int, _frame: object) -> None:
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    """Parse ``argv`` (default: ``sys.argv[1:]``), run the sub-command, return its exit code.

    SIGTERM is turned into KeyboardInterrupt for the duration of the command, so a
    killed run closes its bags and stops its child nodes as Ctrl-C would (exit 130).
    """
    args = build_parser().parse_args(argv)
    # SIGTERM ends a command like Ctrl-C does: bags are closed, child nodes stopped.
    previous = signal.signal(signal.SIGTERM, _interrupt)
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # `diesel-ros bag info BAG | head`
        return 0
    finally:
        signal.signal(signal.SIGTERM, previous)
