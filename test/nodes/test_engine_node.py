"""The engine node in process: lockstep samples equal the ROS-free core, bad commands."""

from __future__ import annotations

import math
import time

import pytest
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import Float64

from diesel_ros import topics
from diesel_ros.engine import EngineConfig, VirtualEngine
from diesel_ros.nodes.engine import EngineNode
from diesel_ros.nodes.gate import SampleGate
from diesel_ros.nodes.parameters import ParameterError, overrides
from diesel_ros.nodes.qos import SAMPLE_QOS


class Driver:
    """A test driver: sends a command after each complete engine sample."""

    def __init__(self, ctx: object, commands: list[float]) -> None:
        self.node = Node("test_driver", context=ctx)
        self.commands = list(commands)
        self.samples: list[dict[str, float]] = []
        self.clock: list[float] = []
        self.pub = self.node.create_publisher(Float64, topics.PUMP_POSITION, SAMPLE_QOS)
        SampleGate(self.node, topics.ENGINE_OUTPUTS, self.on_sample)
        self.node.create_subscription(
            ClockMsg, topics.CLOCK,
            lambda m: self.clock.append(m.clock.sec + m.clock.nanosec * 1e-9), SAMPLE_QOS)

    def on_sample(self, values: dict[str, float], valid: bool) -> None:
        self.samples.append(values)
        if len(self.samples) <= len(self.commands):
            self.pub.publish(Float64(data=self.commands[len(self.samples) - 1]))


def _run(executor, spin, ctx, commands, **params):
    engine = EngineNode(context=ctx, parameter_overrides=overrides(mode="lockstep", **params))
    driver = Driver(ctx, commands)
    executor.add_node(engine)
    executor.add_node(driver.node)
    assert spin(executor, lambda: len(driver.samples) > len(commands), timeout=20.0)
    return engine, driver


def test_lockstep_matches_core(executor, spin, ros_context) -> None:
    commands = [0.3] * 5 + [0.7] * 20 + [0.4] * 10
    engine, driver = _run(executor, spin, ros_context, commands)
    core = VirtualEngine(EngineConfig())
    expected = [core.reset()] + [core.step(t) for t in commands]
    for got, want in zip(driver.samples, expected, strict=True):
        for topic in topics.ENGINE_OUTPUTS:
            assert got[topic] == want.as_dict()[topics.SIGNAL_OF_TOPIC[topic]]
    assert engine.k == len(commands)
    # /clock carries k*Ts for sample k
    assert spin(executor, lambda: len(driver.clock) > len(commands), timeout=5.0)
    assert driver.clock == pytest.approx([k * 0.1 for k in range(len(commands) + 1)])


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, -0.5, 1.5])
def test_bad_commands_rejected_and_counted(executor, spin, ros_context, bad) -> None:
    commands = [0.5, 0.5, bad, bad, 0.5]
    engine, driver = _run(executor, spin, ros_context, commands)
    assert engine.guard.rejected == 2
    core = VirtualEngine(EngineConfig())
    expected = [core.reset()] + [core.step(0.5) for _ in commands]  # last valid one held
    assert driver.samples[-1][topics.SPEED] == expected[-1].speed
    assert all(math.isfinite(v) for s in driver.samples for v in s.values())


def test_bad_parameter_is_a_clear_error(ros_context) -> None:
    with pytest.raises(ParameterError, match="sample_time"):
        EngineNode(context=ros_context, parameter_overrides=overrides(sample_time=-1.0))
    with pytest.raises(ParameterError, match="mode"):
        EngineNode(context=ros_context, parameter_overrides=overrides(mode="fast"))
    with pytest.raises(ParameterError, match="executor"):
        EngineNode(context=ros_context, parameter_overrides=overrides(executor="multi"))
    with pytest.raises(ParameterError, match="model"):
        EngineNode(context=ros_context, parameter_overrides=overrides(plant="neural"))


def test_late_driver_gets_sample_zero(executor, spin, ros_context) -> None:
    engine = EngineNode(context=ros_context,
                        parameter_overrides=overrides(republish_period=0.5))
    executor.add_node(engine)
    spin(executor, lambda: False, timeout=0.2)  # sample 0 went out before anyone listened
    driver = Driver(ros_context, [0.4, 0.4])
    executor.add_node(driver.node)
    assert spin(executor, lambda: len(driver.samples) >= 3, timeout=10.0)
    assert engine.k == 2


class SlowFirstDriver(Driver):
    """A driver whose first answer takes longer than the engine's re-send period."""

    def on_sample(self, values: dict[str, float], valid: bool) -> None:
        if not self.samples:
            time.sleep(0.3)
        super().on_sample(values, valid)


def test_slow_first_answer_does_not_shift_the_commands(executor, spin, ros_context) -> None:
    """Sample 0 is not re-sent to a driver that has it, however slow its first answer.

    Before, a first answer slower than ``republish_period`` drew a second sample 0, the
    driver answered both, and every later sample took its predecessor's command: a
    lockstep result that depended on wall-clock time.
    """
    commands = [0.3, 0.7, 0.2, 0.9, 0.5]
    engine = EngineNode(context=ros_context, parameter_overrides=overrides(
        mode="lockstep", republish_period=0.01))
    driver = SlowFirstDriver(ros_context, commands)
    applied: list[float] = []
    driver.node.create_subscription(Float64, topics.APPLIED_PUMP_POSITION,
                                    lambda m: applied.append(m.data), SAMPLE_QOS)
    executor.add_node(engine)
    executor.add_node(driver.node)
    assert spin(executor, lambda: len(applied) >= len(commands), timeout=20.0)
    assert driver.clock.count(0.0) == 1
    assert applied[:len(commands)] == commands


def test_load_steps_can_be_set_and_default_to_none(executor, spin, ros_context) -> None:
    """A tuple-of-pairs field with an empty default takes a flat double array."""
    engine = EngineNode(context=ros_context, parameter_overrides=overrides(
        mode="lockstep", load_steps=[8.0, 0.02, 12.0, 0.0175]))
    assert list(engine.get_parameter("load_steps").value) == [8.0, 0.02, 12.0, 0.0175]
    assert engine.plant.config.load_steps == ((8.0, 0.02), (12.0, 0.0175))
    plain = EngineNode(context=ros_context, parameter_overrides=overrides(mode="lockstep"))
    assert plain.plant.config.load_steps == ()
