"""The realtime engine's command watchdog: limp-home while stale, the command back after.

And /engine/applied_pump_position: one value per sample, in both modes, the one applied.
"""

from __future__ import annotations

import time

from rclpy.node import Node
from std_msgs.msg import Float64

from diesel_ros import topics
from diesel_ros.nodes.engine import EngineNode
from diesel_ros.nodes.parameters import overrides
from diesel_ros.nodes.qos import SAMPLE_QOS


class _Commander:
    """Publishes ``value`` on every engine sample while ``on`` (wall-clock free driver)."""

    def __init__(self, ctx: object, value: float) -> None:
        self.node = Node("commander", context=ctx)
        self.value, self.on = value, True
        self.applied: list[tuple[float, float]] = []  # (wall s, applied)
        self.pub = self.node.create_publisher(Float64, topics.PUMP_POSITION, SAMPLE_QOS)
        self.node.create_subscription(Float64, topics.SPEED, self._on_speed, SAMPLE_QOS)
        self.node.create_subscription(
            Float64, topics.APPLIED_PUMP_POSITION,
            lambda m: self.applied.append((time.monotonic(), m.data)), SAMPLE_QOS)

    def _on_speed(self, _msg: Float64) -> None:
        if self.on:
            self.pub.publish(Float64(data=self.value))


def test_stale_command_engages_limp_home_then_the_command_returns(
        executor, spin, ros_context) -> None:
    engine = EngineNode(context=ros_context, parameter_overrides=overrides(
        mode="realtime", start_delay=0.0, command_timeout=0.3, initial_pump_position=0.4))
    driver = _Commander(ros_context, 0.55)
    executor.add_node(engine)
    executor.add_node(driver.node)
    assert spin(executor, lambda: engine.k >= 10, timeout=10.0)
    assert engine.stale_episodes == 0 and engine.applied == 0.55
    driver.on = False
    cut = time.monotonic()
    spin(executor, lambda: time.monotonic() - cut > 1.5, timeout=5.0)
    assert engine.stale_episodes == 1 and engine.pacing.limp.engaged
    limping = [a for t, a in driver.applied if t > cut + 0.5]
    assert limping and all(0.0 <= a <= engine.pacing.limp.config.pump_max for a in limping)
    assert any(abs(a - 0.55) > 1e-6 for a in limping)  # the governor, not the held value
    driver.on = True
    back = time.monotonic()
    assert spin(executor, lambda: not engine.pacing.limp.engaged, timeout=5.0)
    spin(executor, lambda: time.monotonic() - back > 0.5, timeout=5.0)
    assert engine.applied == 0.55 and engine.stale_episodes == 1
    # one applied value per sample: as many as the samples stepped (give or take the last)
    assert abs(len(driver.applied) - engine.k) <= 2


def test_lockstep_publishes_the_applied_command_and_logs_max_samples(
        executor, spin, ros_context) -> None:
    engine = EngineNode(context=ros_context, parameter_overrides=overrides(
        mode="lockstep", max_samples=8, start_delay=0.0))
    driver = _Commander(ros_context, 0.35)
    executor.add_node(engine)
    executor.add_node(driver.node)
    assert spin(executor, lambda: engine.finished, timeout=10.0)
    spin(executor, lambda: False, timeout=0.3)
    assert engine.k == 7 and engine.stale_episodes == 0
    assert [a for _, a in driver.applied] == [0.35] * 8  # samples 0..7, once each


def test_watchdog_is_off_with_zero_timeout(executor, spin, ros_context) -> None:
    engine = EngineNode(context=ros_context, parameter_overrides=overrides(
        mode="realtime", start_delay=0.0, command_timeout=0.0))
    driver = _Commander(ros_context, 0.5)
    executor.add_node(engine)
    executor.add_node(driver.node)
    assert spin(executor, lambda: engine.k >= 5, timeout=10.0)
    driver.on = False
    stop = time.monotonic()
    spin(executor, lambda: time.monotonic() - stop > 0.8, timeout=5.0)
    assert engine.stale_episodes == 0 and engine.applied == 0.5
