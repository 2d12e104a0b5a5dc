"""The nmpc node in process: answers, holds, live weight, errors, and in the lockstep loop."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import Float64

from diesel_ros import topics
from diesel_ros.nodes.nmpc import DIAGNOSTICS, NmpcNode
from diesel_ros.nodes.parameters import ParameterError, overrides
from diesel_ros.nodes.qos import SAMPLE_QOS
from diesel_ros.system.loop import LoopSpec, at_rest, load_profile, loop_parameters, run_loop

MODEL = Path(__file__).resolve().parents[2] / "models" / "default"


class FakeLoop:
    """Publishes one engine sample plus references, collects the command that answers."""

    def __init__(self, ctx: object) -> None:
        self.node = Node("fake_loop", context=ctx)
        self.pubs = {t: self.node.create_publisher(Float64, t, SAMPLE_QOS)
                     for t in (*topics.ENGINE_OUTPUTS, topics.REFERENCE_SPEED,
                               topics.REFERENCE_OPACITY)}
        self.commands: list[float] = []
        self.diag: dict[str, list[float]] = {n: [] for n in DIAGNOSTICS}
        self.node.create_subscription(Float64, topics.PUMP_POSITION,
                                      lambda m: self.commands.append(m.data), SAMPLE_QOS)
        for n in DIAGNOSTICS:
            self.node.create_subscription(Float64, f"/nmpc/{n}",
                                          lambda m, n=n: self.diag[n].append(m.data), SAMPLE_QOS)

    def send(self, speed: float = 1000.0, ref: float = 1000.0) -> None:
        values = {topics.SPEED: speed, topics.INTAKE_PRESSURE: 112.0, topics.AIRFLOW: 0.075,
                  topics.FUEL_FLOW: 0.002, topics.OPACITY: 0.5,
                  topics.REFERENCE_SPEED: ref, topics.REFERENCE_OPACITY: 1.0}
        for t, v in values.items():
            self.pubs[t].publish(Float64(data=v))


@pytest.fixture
def nmpc_loop(executor, spin, ros_context):
    node = NmpcNode(context=ros_context, parameter_overrides=overrides(
        model=str(MODEL), opacity_weight=1.0, max_solve_time=10.0))  # no deadline: load
    loop = FakeLoop(ros_context)
    executor.add_node(node)
    executor.add_node(loop.node)
    assert spin(executor, lambda: all(p.get_subscription_count() > 0 for t, p in loop.pubs.items()
                                      if t != topics.FUEL_FLOW)
                and loop.node.count_publishers(topics.PUMP_POSITION) > 0, timeout=10)
    return node, loop


def test_answers_every_sample_inside_the_bounds(nmpc_loop, executor, spin) -> None:
    node, loop = nmpc_loop
    for k in range(12):
        loop.send(speed=1000.0 + 2 * k, ref=1000.0 if k < 4 else 1400.0)
        assert spin(executor, lambda k=k: len(loop.commands) > k, timeout=5)
    assert all(0.0 <= u <= 1.0 for u in loop.commands)
    assert len(node.controller.solve_ms) == 12
    assert spin(executor, lambda: len(loop.diag["solve_ms"]) == 12, timeout=5)
    assert max(loop.commands[4:]) > max(loop.commands[:4])  # the step asks for more fuel


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_non_finite_input_holds_the_command(nmpc_loop, executor, spin, bad) -> None:
    node, loop = nmpc_loop
    loop.send()
    assert spin(executor, lambda: len(loop.commands) == 1, timeout=5)
    loop.send(speed=bad)
    assert spin(executor, lambda: len(loop.commands) == 2, timeout=5)
    assert loop.commands[1] == loop.commands[0] and node.rejected == 1


def test_opacity_weight_live_the_rest_fixed(nmpc_loop) -> None:
    node, _ = nmpc_loop
    assert node.set_parameters([Parameter("opacity_weight", value=30.0)])[0].successful
    assert node.controller.opacity_weight == 30.0
    assert not node.set_parameters([Parameter("opacity_weight", value=-1.0)])[0].successful
    assert not node.set_parameters([Parameter("horizon", value=20)])[0].successful
    assert node.controller.opacity_weight == 30.0 and node.controller.horizon == 10


def test_without_model_the_shipped_one_is_used(ros_context) -> None:
    node = NmpcNode(context=ros_context)  # ros2 run diesel_ros nmpc, no parameter
    assert node.controller.delay == 4 and node.controller.horizon == 10
    node.destroy_node()


def test_bad_parameters_are_clear_errors(ros_context, tmp_path) -> None:
    with pytest.raises(ParameterError, match="exceed the model's delay"):
        NmpcNode(context=ros_context, parameter_overrides=overrides(model=str(MODEL), horizon=4))
    with pytest.raises(ParameterError, match="sample_time"):
        NmpcNode(context=ros_context, parameter_overrides=overrides(model=str(MODEL),
                                                                     sample_time=0.05))
    (tmp_path / "model.json").write_text("{not json")
    with pytest.raises(ParameterError):
        NmpcNode(context=ros_context, parameter_overrides=overrides(model=str(tmp_path)))


def test_loop_parameters_drive_the_nmpc_node() -> None:
    spec = LoopSpec(controller="nmpc", model=MODEL, opacity_weight=3.0, n_samples=10)
    params = loop_parameters(spec)
    assert spec.controller_node == "nmpc" and "controller" not in params
    assert params["nmpc"]["opacity_weight"] == 3.0 and params["nmpc"]["model"] == str(MODEL)
    assert "init_command" in at_rest(load_profile(""), "nmpc")["controller_params"]


def test_lockstep_loop_tracks_a_step_on_the_physics_engine(tmp_path) -> None:
    yaml = tmp_path / "step.yaml"
    yaml.write_text("initial_speed: 1000\nsegments:\n  - {hold: 1}\n  - {step: 1300, hold: 3}\n")
    profile = load_profile(str(yaml))
    spec = LoopSpec(n_samples=profile.n_samples, controller="nmpc", plant="physics",
                    model=MODEL, opacity_weight=0.0, profile_file=str(yaml),
                    **at_rest(profile, "nmpc"))
    spec.controller_params["max_solve_time"] = 10.0
    result = run_loop(spec)
    speed = np.asarray(result.signals["speed"])
    assert len(result.solve_ms) == profile.n_samples and result.rejected == 0
    assert abs(np.mean(speed[-5:]) - 1300.0) < 30.0  # model error, no integral action
