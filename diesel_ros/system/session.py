"""Run several diesel_ros nodes in one process, on an isolated context, in lockstep.

The ``diesel-ros`` commands (record, sweep, loop), the benchmarks and the tests drive the
very nodes users start with ``ros2 run``, only in one process and one executor, so that
twenty minutes of engine time take seconds and nothing differs from the deployed code.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from types import TracebackType
from typing import Protocol, TypeVar

import rclpy
from rclpy.executors import Executor
from rclpy.node import Node

from diesel_ros.interrupt import safe_point
from diesel_ros.nodes.recorder_tap import message_type_name, tap_publisher
from diesel_ros.nodes.runtime import make_executor
from diesel_ros.ros_env import localhost_environment

NodeT = TypeVar("NodeT", bound=Node)


class Tappable(Protocol):
    """A recorder that takes in-process publishers (``Recorder.tap``)."""

    def tap(self, topic: str, msgtype: str) -> Callable[[bytes], None] | None:
        """The sink for a publisher of ``topic``, or None when the topic is not recorded."""


class SessionTimeoutError(RuntimeError):
    """The loop did not reach its goal in time (a node stopped answering)."""


class LocalSession:
    """A context, an executor and the nodes on them; ``with`` shuts everything down.

    ``executor="events"`` uses rclpy's EventsExecutor (about 10x fewer microseconds per
    callback in one process, docs/BENCHMARKS.md); ``"single"`` the SingleThreadedExecutor.
    """

    def __init__(self, executor: str = "single") -> None:
        domain = localhost_environment(claim=True)
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain)
        try:
            self.executor: Executor = make_executor(executor, self.context)
        except ValueError:
            rclpy.shutdown(context=self.context)
            raise
        self.nodes: list[Node] = []

    def add(self, factory: Callable[..., NodeT], **kwargs: object) -> NodeT:
        """Build a node on this session's context and add it to the executor."""
        return self.add_node(factory(context=self.context, **kwargs))

    def add_node(self, node: NodeT) -> NodeT:
        """Add a node built elsewhere on :attr:`context` (a user's); closed with the rest."""
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def tap(self, recorder: Tappable) -> int:
        """Hand ``recorder`` every message the other nodes publish on a topic it records.

        Call it once every node is added and before spinning: publishers created later
        are not tapped. Returns how many publishers were tapped. The recorder then reads
        none of them from DDS and the engine need not wait for an acknowledgment
        (:mod:`diesel_ros.nodes.recorder_tap`: why, and what it saves).
        """
        tapped = 0
        for node in self.nodes:
            if node is recorder:
                continue
            for publisher in list(node.publishers):
                sink = recorder.tap(publisher.topic_name, message_type_name(publisher.msg_type))
                if sink is not None:
                    tap_publisher(publisher, sink)
                    tapped += 1
        return tapped

    def spin_until(
        self, done: Callable[[], bool], timeout: float, what: str = "the loop"
    ) -> None:
        """Spin until ``done()``; :class:`SessionTimeoutError` if no progress for ``timeout`` s."""
        deadline = time.monotonic() + timeout
        while not done():
            safe_point()  # between executor turns: where a Ctrl-C may end the run
            self.executor.spin_once(timeout_sec=0.05)
            if time.monotonic() > deadline:
                raise SessionTimeoutError(f"{what} did not finish within {timeout} s")

    def drain(self, rounds: int = 50) -> None:
        """Serve what is still queued (the recorder's last messages) before closing."""
        for _ in range(rounds):
            self.executor.spin_once(timeout_sec=0.0)

    def close(self) -> None:
        """Close every node (the recorder's bag first of all), then the context."""
        for node in reversed(self.nodes):
            closer = getattr(node, "close", None)
            if callable(closer):
                closer()
            self.executor.remove_node(node)
            node.destroy_node()
        self.nodes.clear()
        self.executor.shutdown(timeout_sec=1.0)
        if self.context.ok():
            rclpy.shutdown(context=self.context)

    def __enter__(self) -> LocalSession:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
