"""The executors nodes spin on: both dispatch callbacks and stop when the context shuts down."""

from __future__ import annotations

import threading
import time

import pytest
import rclpy
from rclpy.node import Node

from diesel_ros.nodes.runtime import EXECUTORS, make_executor, spin
from diesel_ros.system.session import LocalSession


@pytest.mark.parametrize("kind", EXECUTORS)
def test_spin_dispatches_and_returns_on_shutdown(ros_context, kind: str) -> None:
    """``EventsExecutor.spin()`` in these wheels dispatches nothing; our loop must."""
    executor = make_executor(kind, ros_context)
    node = Node("spin_probe", context=ros_context)
    ticks: list[float] = []

    def tick() -> None:
        ticks.append(time.monotonic())
        if len(ticks) == 3:
            rclpy.shutdown(context=ros_context)

    node.create_timer(0.01, tick)
    executor.add_node(node)
    # Should the loop hang, shut down from outside so that the test fails instead.
    safety = threading.Timer(5.0, lambda: ros_context.ok() and rclpy.shutdown(context=ros_context))
    safety.start()
    t0 = time.monotonic()
    try:
        spin(executor, ros_context)
    finally:
        safety.cancel()
    assert len(ticks) == 3
    assert time.monotonic() - t0 < 4.0
    executor.remove_node(node)
    node.destroy_node()


def test_unknown_executor_is_a_clear_error() -> None:
    with pytest.raises(ValueError, match="executor"):
        make_executor("multi")
    with pytest.raises(ValueError, match="executor"):
        LocalSession("multi")
