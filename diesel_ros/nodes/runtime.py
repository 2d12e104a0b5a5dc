"""How an executable runs its node: the executor, the spin loop, a quiet end.

Every ``main()`` goes through :func:`run_node`, so that all the executables start, spin
and stop the same way on Ctrl-C, SIGTERM and a launch shutdown, and a bad parameter or a
malformed ``--ros-args`` is one error line with exit code 2, never a traceback.
"""

from __future__ import annotations

import sys
from collections.abc import Callable

import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.exceptions import ParameterException
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node

from diesel_ros.nodes.parameters import ParameterError, declare_str

__all__ = ["EXECUTORS", "declare_executor", "make_executor", "run_node", "spin"]

#: Executors an executable can spin on (the ``executor`` parameter of a node that offers it).
EXECUTORS = ("single", "events")


def declare_executor(node: Node, default: str = "single") -> str:
    """Offer the ``executor`` parameter; :func:`run_node` spins the node on that executor.

    ``events`` is rclpy's EventsExecutor: far fewer microseconds per callback, so a
    lockstep loop across processes runs faster (docs/BENCHMARKS.md), but no message info
    (publication stamps) for subscribers, so only nodes that need none offer it.
    """
    kind = declare_str(node, "executor", default, "executor this node spins on", EXECUTORS)
    node.spin_executor = kind  # type: ignore[attr-defined]
    return kind


def make_executor(kind: str, context: rclpy.Context | None = None) -> Executor:
    """A SingleThreadedExecutor (``single``) or an EventsExecutor (``events``)."""
    if kind == "events":
        from rclpy.experimental import EventsExecutor

        return EventsExecutor(context=context)
    if kind == "single":
        return SingleThreadedExecutor(context=context)
    raise ValueError(f"executor must be one of {list(EXECUTORS)}, got {kind!r}")


def spin(executor: Executor, context: rclpy.Context | None = None) -> None:
    """Spin until the context shuts down (Ctrl-C, SIGTERM, launch shutdown).

    A loop of ``spin_once`` rather than ``spin()``: in these rclpy wheels
    ``EventsExecutor.spin()`` busy-waits at full CPU, dispatches no callback and ignores
    SIGINT (measured), while its ``spin_once`` works; the loop serves both executors.
    """
    ok = (context or rclpy.get_default_context()).ok
    try:
        while ok():
            executor.spin_once(timeout_sec=0.1)
    except ExternalShutdownException:  # the EventsExecutor's way to say the context ended
        pass


def run_node(
    factory: Callable[..., Node],
    args: list[str] | None = None,
    *,
    finalize: Callable[[Node], None] | None = None,
) -> int:
    """Start an executable's node, spin it, end quietly; returns the process exit code.

    ``finalize`` runs once after spinning ends (Ctrl-C, SIGTERM, launch shutdown), before
    the node is destroyed: the recorder closes its bag there so nothing is lost.
    """
    try:
        context = rclpy.init(args=args)
    except RCLError as exc:
        # A malformed --params-file or bad --ros-args: say so, without a traceback.
        print(f"error: could not start ROS: {exc}", file=sys.stderr)
        return 2
    try:
        with context:
            try:
                node = factory()
            except (ParameterError, ParameterException) as exc:
                print(f"error: bad parameter: {exc}", file=sys.stderr)
                return 2
            executor = make_executor(getattr(node, "spin_executor", "single"))
            executor.add_node(node)
            try:
                spin(executor)  # returns when the context shuts down
            except KeyboardInterrupt:
                pass
            except RCLError:
                # A signal can shut the context down while the executor builds its wait
                # set; that is a normal stop, anything else is a real error.
                if rclpy.ok():
                    raise
            finally:
                if finalize is not None:
                    finalize(node)
                executor.remove_node(node)
                node.destroy_node()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    return 0
