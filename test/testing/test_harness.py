"""run_against_engine (the ``diesel_loop`` fixture): alignment, plants, parameters, errors."""

from __future__ import annotations

import os

import numpy as np
import pytest
from rclpy.node import Node
from std_msgs.msg import Float64

from diesel_ros import topics
from diesel_ros.control import BaselineController, closed_loop_metrics, run_closed_loop
from diesel_ros.engine import EngineConfig, VirtualEngine
from diesel_ros.nodes.baseline import BaselineNode
from diesel_ros.nodes.gate import SampleGate
from diesel_ros.nodes.qos import SAMPLE_QOS
from diesel_ros.signals.reference import ReferenceProfile, acceleration_profile
from diesel_ros.testing import LockstepError, LoopTimeoutError, run_against_engine

CORE_SIGNALS = ("speed", "intake_pressure", "airflow", "fuel_flow", "opacity", "pump_position",
                "speed_ref", "opacity_ref")


class Answers(Node):
    """Answers the first ``limit`` samples with T = 0.4 (gated on speed and reference)."""

    def __init__(self, limit: int = 10**9, **kwargs: object) -> None:
        super().__init__("answers", **kwargs)
        self.limit, self.answered = limit, 0
        self.pub = self.create_publisher(Float64, topics.PUMP_POSITION, SAMPLE_QOS)
        SampleGate(self, (topics.SPEED, topics.REFERENCE_SPEED), self.on_sample)

    def on_sample(self, _values: dict[str, float], _valid: bool) -> None:
        if self.answered < self.limit:
            self.answered += 1
            self.pub.publish(Float64(data=0.4))


class NoDriver(Node):
    """Listens to the engine but never creates a pump_position publisher."""

    def __init__(self, **kwargs: object) -> None:
        super().__init__("no_driver", **kwargs)
        self.create_subscription(Float64, topics.SPEED, lambda _m: None, SAMPLE_QOS)


class Eager(Node):
    """Answers every message of both inputs: two commands per sample."""

    def __init__(self, **kwargs: object) -> None:
        super().__init__("eager", **kwargs)
        pub = self.create_publisher(Float64, topics.PUMP_POSITION, SAMPLE_QOS)
        for topic in (topics.SPEED, topics.REFERENCE_SPEED):
            self.create_subscription(Float64, topic, lambda _m: pub.publish(Float64(data=0.4)),
                                     SAMPLE_QOS)


def test_signals_line_up_with_the_ros_free_loop(diesel_loop) -> None:
    """Index k of every array is sample k: identical to the core's closed loop, bit for bit."""
    before = os.environ.get("ROS_DOMAIN_ID")
    run = diesel_loop(BaselineNode, 120)
    assert os.environ.get("ROS_DOMAIN_ID") == before  # the run's domain is its own business
    profile = acceleration_profile()
    plant = VirtualEngine(EngineConfig(initial_pump_position=run.initial_pump_position))
    core = run_closed_loop(plant, BaselineController(), profile, 120)
    for name in CORE_SIGNALS:
        np.testing.assert_array_equal(run.signals[name], core[name], err_msg=name)
    assert run.metrics == closed_loop_metrics(core, 0.1)
    k = np.arange(120)
    np.testing.assert_array_equal(run.reference_speed, [profile.speed(i + 1) for i in k])
    np.testing.assert_array_equal(run.reference_opacity, [profile.opacity(i + 4) for i in k])
    np.testing.assert_allclose(run.time, k * 0.1)
    assert run.n_samples == 120 and run.rejected == 0 and run.delay == 4
    assert set(run.metrics) == {"speed_rmse", "speed_rmse_transient", "opacity_peak",
                                "opacity_excess"}
    # the engine starts at rest at the profile's first speed (the baseline's integrator
    # does not: it starts at 0.3 and kicks the speed up first)
    assert run.speed[0] == pytest.approx(1000.0, abs=1e-6)


def test_neural_plant_from_a_model(diesel_loop, engine_model_dir) -> None:
    from diesel_ros.identification import NeuralEnginePlant, load_model

    model = load_model(engine_model_dir)
    run = diesel_loop(BaselineNode, 60, plant="neural", model=engine_model_dir)
    assert run.sample_time == model.sample_time and run.delay == model.delay
    plant = NeuralEnginePlant(model, model.sample_time, run.initial_pump_position)
    core = run_closed_loop(plant, BaselineController(), acceleration_profile(), 60)
    for name in CORE_SIGNALS:
        np.testing.assert_array_equal(run.signals[name], core[name], err_msg=name)
    assert np.all(np.isfinite(run.speed)) and len(run.opacity) == 60


def test_engine_parameters_profile_object_and_plain_callables(diesel_loop) -> None:
    """``**engine_params`` reach the engine; a ReferenceProfile works; ``(context) -> Node``."""
    profile = ReferenceProfile.from_dict({"initial_speed": 1200.0,
                                          "segments": [{"hold": 1.0}, {"step": 1500.0}]})
    made: list[Answers] = []

    def factory(ctx: object) -> Answers:  # positional context, no parameters
        made.append(Answers(context=ctx))
        return made[-1]

    light = diesel_loop(factory, 30, profile=profile, initial_pump_position=0.4)
    heavy = diesel_loop(Answers, 30, profile=profile, initial_pump_position=0.4, load_c=0.03)
    assert made and light.node is made[0] and light.node.answered == 30
    np.testing.assert_array_equal(light.speed_ref, [1200.0] * 10 + [1500.0] * 20)
    assert light.initial_pump_position == 0.4
    assert light.speed[0] == pytest.approx(VirtualEngine(EngineConfig(
        initial_pump_position=0.4)).reset().speed)
    assert heavy.speed[-1] < light.speed[-1] - 50  # same T = 0.4, more load torque
    with pytest.raises(TypeError, match=r"unknown engine parameter\(s\) \['load_x'\]"):
        diesel_loop(Answers, 5, load_x=1.0)
    with pytest.raises(TypeError, match="'max_samples' is set by run_against_engine"):
        diesel_loop(Answers, 5, max_samples=3)


def test_node_parameters_reach_a_node_class(diesel_loop) -> None:
    run = diesel_loop(BaselineNode, 20, node_params={"kp": 0.003})
    assert run.node.get_parameter("kp").value == 0.003
    assert run.node.get_parameter("use_sim_time").value is True


def test_a_node_that_stops_answering_is_named_not_a_hang() -> None:
    with pytest.raises(LoopTimeoutError,
                       match=r"no /engine/pump_position after sample 5 \(t = 0.5 s\) in 1 s.*"
                             r"answered 5 of 6 samples"):
        run_against_engine(lambda context: Answers(limit=5, context=context), 50, timeout=1.0)


def test_a_node_that_never_answers() -> None:
    with pytest.raises(LoopTimeoutError, match="no /engine/pump_position after sample 0"):
        run_against_engine(lambda context: Answers(limit=0, context=context), 10, timeout=1.0)


def test_without_a_pump_publisher_the_engine_never_starts() -> None:
    with pytest.raises(LoopTimeoutError, match=r"the engine sent no sample in 1 s: it waits for "
                       r"a /engine/pump_position publisher \(found 0\)"):
        run_against_engine(NoDriver, 10, timeout=1.0)


def test_two_answers_per_sample_break_lockstep() -> None:
    with pytest.raises(LockstepError, match="answer each sample exactly once"):
        run_against_engine(Eager, 20, timeout=2.0)


def test_a_controller_of_the_registry_by_name_runs_as_diesel_ros_loop(diesel_loop) -> None:
    """``diesel_loop("baseline", n)``: the shipped baseline, started at rest as the loop is."""
    from diesel_ros.system.loop import LoopSpec, at_rest, run_loop

    profile = acceleration_profile()
    n = profile.n_samples
    run = diesel_loop("baseline", n)
    loop = run_loop(LoopSpec(n_samples=n, controller="baseline", **at_rest(profile, "baseline")))
    for name in ("speed", "opacity", "pump_position", "intake_pressure"):
        np.testing.assert_array_equal(run.signals[name], loop.signals[name], err_msg=name)
    assert run.rejected == 0 and type(run.node).__name__ == "BaselineNode"


def test_an_unknown_controller_name_is_one_clear_error(diesel_loop) -> None:
    from diesel_ros.system.controllers import UnknownControllerError

    with pytest.raises(UnknownControllerError, match=r"unknown controller 'pid'.*baseline"):
        diesel_loop("pid", 10)
