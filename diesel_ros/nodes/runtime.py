"""How an executable runs its node: the executor, the spin loop, a quiet end.

Every ``main()`` goes through :func:`run_node`, so that all the executables start, spin
and stop the same way on Ctrl-C, SIGTERM and a launch shutdown, and a bad parameter or a
malformed ``--ros-args`` is one error line with exit code 2, never a traceback.
"""

from __future__ import annotations

import os
import signal
import sys
from collections.abc import Callable
from types import FrameType
from typing import Any, TextIO, TypeVar

import rclpy
from rclpy._rclpy_pybind11 import RCLError, UnknownROSArgsError
from rclpy.exceptions import ParameterException
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from diesel_ros.nodes.options import ExecutorKind
from diesel_ros.nodes.parameters import (
    ParameterError,
    check_params_files,
    check_undeclared,
    declare_choice,
)

__all__ = ["EXECUTORS", "StopSignals", "declare_executor", "make_executor", "run_node", "spin"]

NodeT = TypeVar("NodeT", bound=Node)

#: Executors an executable can spin on (the ``executor`` parameter of a node that offers it).
EXECUTORS = tuple(k.value for k in ExecutorKind)


def declare_executor(node: Node, default: str = "single") -> str:
    """Offer the ``executor`` parameter; :func:`run_node` spins the node on that executor.

    ``events`` is rclpy's EventsExecutor: far fewer microseconds per callback, so a
    lockstep loop across processes runs faster (docs/BENCHMARKS.md), but no message info
    (publication stamps) for subscribers, so only nodes that need none offer it.
    """
    kind = declare_choice(node, "executor", ExecutorKind(default), "executor this node spins on")
    node.spin_executor = kind  # type: ignore[attr-defined]
    return kind.value


def _events_executor(context: rclpy.Context | None) -> Executor:
    """The EventsExecutor of rclpy, also where ``sys.stderr`` is not a real file.

    Its constructor calls ``faulthandler.enable()``, which needs ``sys.stderr.fileno()``:
    under pytest's capture, or any caller that swapped stderr for a Python stream, that
    raised ``io.UnsupportedOperation`` (``error: fileno``). The crash dump then goes to the
    process's own stderr (``sys.__stderr__``), or nowhere when the process has none.
    """
    from rclpy.experimental import EventsExecutor

    try:
        sys.stderr.fileno()
    except (AttributeError, OSError, ValueError):  # UnsupportedOperation is both
        pass
    else:
        return EventsExecutor(context=context)
    saved = sys.stderr
    sys.stderr = sys.__stderr__ if sys.__stderr__ is not None else _devnull()
    try:
        return EventsExecutor(context=context)
    finally:
        sys.stderr = saved


def _devnull() -> TextIO:
    """A stream with a file descriptor for faulthandler when the process has no stderr."""
    global _DEVNULL
    if _DEVNULL is None:
        _DEVNULL = open(os.devnull, "w")  # noqa: SIM115 - kept open for faulthandler
    return _DEVNULL


_DEVNULL: TextIO | None = None


def make_executor(kind: str, context: rclpy.Context | None = None) -> Executor:
    """A SingleThreadedExecutor (``single``) or an EventsExecutor (``events``)."""
    if kind == ExecutorKind.EVENTS:
        return _events_executor(context)
    if kind == ExecutorKind.SINGLE:
        return SingleThreadedExecutor(context=context)
    raise ValueError(f"executor must be one of {list(EXECUTORS)}, got {kind!r}")


class StopSignals:
    """SIGINT and SIGTERM ask the node to stop; the first one counts, the rest are ignored.

    Ctrl-C in a terminal under ``ros2 launch`` reaches every node twice (from the terminal,
    then forwarded by launch), and launch at its current versions forwards no SIGTERM at
    all. rclpy's own handlers shut the context down on the first signal and raise
    KeyboardInterrupt on the second, possibly in the middle of the recorder closing its
    bag. So the executables install these handlers instead (rclpy's are off): a signal
    only sets :attr:`requested`, the spin loop ends, and the node is finalized and
    destroyed on a live context, whatever arrives meanwhile.
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self) -> None:
        self.requested: int | None = None  #: the first signal received
        self.count = 0
        self._previous: dict[int, Any] = {}

    def _handle(self, signum: int, _frame: FrameType | None) -> None:
        self.count += 1
        if self.requested is None:
            self.requested = signum

    def __enter__(self) -> StopSignals:
        for sig in self.SIGNALS:
            self._previous[sig] = signal.signal(sig, self._handle)
        return self

    def __exit__(self, *exc: object) -> None:
        # Once a stop was asked for, the process is on its way out: later signals (the
        # second Ctrl-C of a terminal under launch) must not turn into KeyboardInterrupt.
        for sig, handler in self._previous.items():
            signal.signal(sig, signal.SIG_IGN if self.requested is not None else handler)


def spin(
    executor: Executor,
    context: rclpy.Context | None = None,
    stop: Callable[[], bool] | None = None,
) -> None:
    """Spin until the context shuts down or ``stop()`` says so.

    A loop of ``spin_once`` rather than ``spin()``: in these rclpy wheels
    ``EventsExecutor.spin()`` busy-waits at full CPU, dispatches no callback and ignores
    SIGINT (measured), while its ``spin_once`` works; the loop serves both executors, and
    its 0.1 s wait bounds how long a stop request waits to be seen.
    """
    ok = (context or rclpy.get_default_context()).ok
    try:
        while ok() and not (stop is not None and stop()):
            executor.spin_once(timeout_sec=0.1)
    except ExternalShutdownException:  # the EventsExecutor's way to say the context ended
        pass


def run_node(
    factory: Callable[..., NodeT],
    args: list[str] | None = None,
    *,
    finalize: Callable[[NodeT], None] | None = None,
) -> int:
    """Start an executable's node, spin it, end quietly; returns the process exit code.

    ``finalize`` runs once after spinning ends (Ctrl-C, SIGTERM, launch shutdown, or the
    node shutting its context down itself), before the node is destroyed and while the
    context still works: the recorder closes its bag there, the controller saves its
    weights, and either may still log. Exit code 0 for every such stop, 2 for a bad
    parameter or malformed ``--ros-args``.
    """
    with StopSignals() as stop:
        try:
            context = rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        except RCLError as exc:
            # A malformed --params-file or bad --ros-args: say so, without a traceback.
            print(f"error: could not start ROS: {exc}", file=sys.stderr)
            return 2
        except UnknownROSArgsError as exc:  # a stray token: `--ros-args foo`, `--ros-args :=`
            print(f"error: could not start ROS: unknown --ros-args {exc}", file=sys.stderr)
            return 2
        with context:
            try:
                node = factory()
            except (ParameterError, ParameterException) as exc:
                print(f"error: bad parameter: {exc}", file=sys.stderr)
                return 2
            try:
                check_undeclared(node)
                check_params_files(node, sys.argv if args is None else args)
            except ParameterError as exc:
                print(f"error: bad parameter: {exc}", file=sys.stderr)
                node.destroy_node()
                return 2
            executor = make_executor(getattr(node, "spin_executor", "single"))
            executor.add_node(node)
            try:
                spin(executor, stop=lambda: stop.requested is not None)
            finally:
                if finalize is not None:
                    finalize(node)
                executor.remove_node(node)
                node.destroy_node()
                executor.shutdown(timeout_sec=1.0)
    return 0
