"""The controller and baseline nodes in process, with a test engine-and-reference driver."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import Float64

from diesel_ros import topics
from diesel_ros.nodes.baseline import BaselineNode
from diesel_ros.nodes.controller import ControllerNode
from diesel_ros.nodes.parameters import ParameterError, overrides
from diesel_ros.nodes.qos import SAMPLE_QOS


class FakeLoop:
    """Publishes one engine sample plus references, collects the command that answers."""

    def __init__(self, ctx: object) -> None:
        self.node = Node("fake_loop", context=ctx)
        self.pubs = {t: self.node.create_publisher(Float64, t, SAMPLE_QOS)
                     for t in (*topics.ENGINE_OUTPUTS, topics.REFERENCE_SPEED,
                               topics.REFERENCE_OPACITY)}
        self.commands: list[float] = []
        self.node.create_subscription(Float64, topics.PUMP_POSITION,
                                      lambda m: self.commands.append(m.data), SAMPLE_QOS)

    def send(self, speed: float = 1000.0, ref: float = 1200.0, opacity: float = 0.0) -> None:
        values = {topics.SPEED: speed, topics.INTAKE_PRESSURE: 110.0, topics.AIRFLOW: 0.07,
                  topics.FUEL_FLOW: 0.002, topics.OPACITY: opacity,
                  topics.REFERENCE_SPEED: ref, topics.REFERENCE_OPACITY: 1.0}
        for t, v in values.items():
            self.pubs[t].publish(Float64(data=v))


def _matched(loop: FakeLoop) -> bool:
    return all(p.get_subscription_count() > 0 for t, p in loop.pubs.items()
               if t != topics.FUEL_FLOW) and loop.node.count_publishers(topics.PUMP_POSITION) > 0


@pytest.fixture
def controller_loop(executor, spin, ros_context, engine_model_dir):
    node = ControllerNode(context=ros_context, parameter_overrides=overrides(
        model=str(engine_model_dir), eta_op=0.2))
    loop = FakeLoop(ros_context)
    executor.add_node(node)
    executor.add_node(loop.node)
    assert spin(executor, lambda: _matched(loop), timeout=10)
    return node, loop


def test_controller_answers_every_sample_and_learns(controller_loop, executor, spin) -> None:
    node, loop = controller_loop
    for k in range(30):
        loop.send(speed=1000.0 + 5 * k)
        assert spin(executor, lambda k=k: len(loop.commands) > k, timeout=5)
    assert all(0.0 <= u <= 1.0 for u in loop.commands)
    assert len(node.criterion) == 30
    assert node.controller.last_diagnostics.update_norm >= 0.0


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_controller_rejects_non_finite_inputs(controller_loop, executor, spin, bad) -> None:
    node, loop = controller_loop
    loop.send()
    assert spin(executor, lambda: len(loop.commands) == 1, timeout=5)
    loop.send(speed=bad)
    assert spin(executor, lambda: len(loop.commands) == 2, timeout=5)
    assert loop.commands[1] == loop.commands[0]  # held, still answered
    assert node.rejected == 1 and node.gate.guard.rejected == 1
    assert all(math.isfinite(x) for x in node.controller.weights)


def test_eta_op_settable_live(controller_loop) -> None:
    node, _ = controller_loop
    result = node.set_parameters([Parameter("eta_op", value=0.8)])
    assert result[0].successful and node.controller.eta_op == 0.8
    bad = node.set_parameters([Parameter("eta_op", value=-1.0)])
    assert not bad[0].successful and node.controller.eta_op == 0.8


def test_stale_inputs_hold_the_command(executor, spin, ros_context, engine_model_dir) -> None:
    node = ControllerNode(context=ros_context, parameter_overrides=overrides(
        model=str(engine_model_dir), sample_time=0.01, stale_periods=5))
    loop = FakeLoop(ros_context)
    executor.add_node(node)
    executor.add_node(loop.node)
    assert spin(executor, lambda: _matched(loop), timeout=10)
    loop.send()
    assert spin(executor, lambda: len(loop.commands) == 1, timeout=5)
    loop.pubs[topics.SPEED].publish(Float64(data=1000.0))  # the rest of the sample never comes
    assert spin(executor, lambda: len(loop.commands) == 2, timeout=5)
    assert node.stale_events >= 1 and loop.commands[1] == loop.commands[0]


def test_controller_without_model_uses_the_shipped_one(ros_context, caplog) -> None:
    """As under the launch file: no model:= is the model in share/diesel_ros/models/default."""
    from diesel_ros.share import default_model

    node = ControllerNode(context=ros_context)
    assert node.controller.delay == 4 and (default_model() / "model.json").is_file()
    node.destroy_node()


def test_controller_without_any_model_is_a_clear_error(ros_context, tmp_path,
                                                       monkeypatch) -> None:
    import diesel_ros.share

    def missing() -> Path:
        raise FileNotFoundError("the diesel_ros share directory is not installed")

    monkeypatch.setattr(diesel_ros.share, "default_model", missing)
    with pytest.raises(ParameterError, match=r"no model:= given.*not installed"):
        ControllerNode(context=ros_context)
    (tmp_path / "model.json").write_text("{not json")
    with pytest.raises(ParameterError):
        ControllerNode(context=ros_context, parameter_overrides=overrides(model=str(tmp_path)))


def test_baseline_node_limits_smoke(executor, spin, ros_context) -> None:
    node = BaselineNode(context=ros_context)
    loop = FakeLoop(ros_context)
    executor.add_node(node)
    executor.add_node(loop.node)
    assert spin(executor, lambda: loop.node.count_publishers(topics.PUMP_POSITION) > 0 and
                loop.pubs[topics.SPEED].get_subscription_count() > 0, timeout=10)
    loop.send(speed=1000.0, ref=2400.0)  # a big step: the smoke map must cap the PI output
    assert spin(executor, lambda: len(loop.commands) == 1, timeout=5)
    assert loop.commands[0] == pytest.approx(node.controller.smoke_map(1000.0, 110.0), abs=1e-9)
    loop.send(speed=math.nan)
    assert spin(executor, lambda: len(loop.commands) == 2, timeout=5)
    assert node.rejected == 1 and loop.commands[1] == loop.commands[0]


def test_opacity_penalty_is_a_node_parameter(ros_context, engine_model_dir) -> None:
    """The excess-only opacity term of the core is reachable from ROS (compare, launch)."""
    node = ControllerNode(context=ros_context, parameter_overrides=overrides(
        model=str(engine_model_dir), opacity_penalty="excess"))
    assert node.controller.config.opacity_penalty == "excess"
    default = ControllerNode(context=ros_context, parameter_overrides=overrides(
        model=str(engine_model_dir)))
    assert default.controller.config.opacity_penalty == "two_sided"  # the paper's (22)
    with pytest.raises(ParameterError, match="opacity_penalty"):
        ControllerNode(context=ros_context, parameter_overrides=overrides(
            model=str(engine_model_dir), opacity_penalty="one_sided"))


def test_start_only_parameters_are_refused_live(controller_loop) -> None:
    """Only eta_op and learning change a running controller; the rest say so."""
    from rclpy.parameter import Parameter

    node, _ = controller_loop
    result = node.set_parameters([Parameter("opacity_penalty", value="excess")])[0]
    assert not result.successful and "read-only" in result.reason  # rclpy's own reason
    assert node.controller.config.opacity_penalty == "two_sided"
    # a batch with a start-only name changes nothing, the live eta_op included
    batch = node.set_parameters_atomically([Parameter("eta_op", value=0.7),
                                            Parameter("model", value="/elsewhere")])
    assert not batch.successful and "read-only" in batch.reason
    assert node.controller.eta_op == 0.2 and node.get_parameter("eta_op").value == 0.2
