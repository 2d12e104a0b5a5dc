"""The NMPC on the shipped identified model: predictions, bounds, fallbacks, tracking."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from diesel_ros.control import closed_loop_metrics, run_closed_loop
from diesel_ros.control.errors import ControlConfigError, ControlInputError
from diesel_ros.control.nmpc import NmpcConfig, NmpcController
from diesel_ros.control.nmpc_model import PUMP, ModelLayout, prediction_function
from diesel_ros.identification import load_model
from diesel_ros.identification.plant import NeuralEnginePlant
from diesel_ros.signals.reference import ReferenceProfile

MODEL = Path(__file__).resolve().parents[2] / "models" / "default"


@pytest.fixture(scope="module")
def model():
    return load_model(MODEL)


@pytest.fixture(scope="module")
def controller(model):
    return NmpcController(model, NmpcConfig(opacity_weight=1.0, max_solve_time=10.0))


def _step_profile(target: float = 1400.0) -> ReferenceProfile:
    return ReferenceProfile.from_dict({
        "initial_speed": 1000.0, "segments": [{"hold": 1.0}, {"step": target, "hold": 4.0}],
        "opacity": {"limit": 1.0}})


def test_casadi_predictions_equal_the_numpy_model(model):
    """The CasADi expressions give the bare model's free run from the same history."""
    rng = np.random.default_rng(3)
    n, k, H = 60, 40, 12
    T = np.clip(0.4 + 0.3 * np.repeat(rng.uniform(-1, 1, n // 5), 5), 0, 1)
    lay = ModelLayout(model)
    initial = {s: np.full(lay.depth, float(model.submodels[s].net.scaling_["y_mean"]))
               for s in lay.outputs}
    sim = model.simulate(T, initial, clip_margin=None)

    def value(signal: str, t: int) -> float:
        return float((T if signal == PUMP else sim[signal])[k + t])

    table = np.asarray(prediction_function(lay, H)(lay.history_vector(value), T[k:k + H]))
    for i, s in enumerate(lay.outputs):
        expected = sim[s][k + 1:k + H + 1]
        np.testing.assert_allclose(table[:, i], expected, rtol=1e-12,
                                   atol=1e-12 * float(np.max(np.abs(expected))))


def test_horizon_must_exceed_the_delay_and_bad_config_is_refused(model):
    with pytest.raises(ControlConfigError, match="exceed the model's delay"):
        NmpcController(model, NmpcConfig(horizon=model.delay))
    for bad in ({"opacity_weight": -1.0}, {"rate_weight": math.nan}, {"horizon": 1},
                {"max_solve_time": 0.0}, {"init_command": 1.5}):
        with pytest.raises(ControlConfigError):
            NmpcConfig(**bad)


def test_bad_inputs_are_refused_with_their_name(controller):
    controller.reset()
    good = {"speed": 1000.0, "intake_pressure": 110.0, "airflow": 0.1, "opacity": 1.0}
    with pytest.raises(ControlInputError, match="opacity"):
        controller.step({**good, "opacity": math.nan}, 1000.0, 1.0)
    with pytest.raises(ControlInputError, match="airflow"):
        controller.step({k: v for k, v in good.items() if k != "airflow"}, 1000.0, 1.0)
    with pytest.raises(ControlInputError, match="speed_ref"):
        controller.step(good, math.inf, 1.0)


def test_commands_and_plans_respect_the_pump_bounds(model, controller):
    """A step beyond the engine's reach asks for full travel: T stays at 1, never above."""
    profile = _step_profile(3000.0)
    t0 = controller.steady_pump(1000.0)
    plant = NeuralEnginePlant(model, 0.1, t0)
    controller.opacity_weight = 0.0
    try:
        run = run_closed_loop(plant, controller, profile, 40)
    finally:
        controller.opacity_weight = 1.0
    T = run["pump_position"]
    assert np.all((T >= 0.0) & (T <= 1.0))
    assert T[15:].max() == pytest.approx(1.0, abs=1e-6)
    plan = controller._plan
    assert plan is not None and np.all((plan >= 0) & (plan <= 1))


class _Broken:
    """A solver stand-in: raises, or returns NaN, as a broken or diverging IPOPT would."""

    def __init__(self, mode: str):
        self.mode = mode

    def __call__(self, **kw):
        if self.mode == "raise":
            raise RuntimeError("evaluation failed")
        n = kw["x0"].size
        return {"x": np.full(n, np.nan), "f": np.nan}

    def stats(self):
        return {"return_status": "Solve_Succeeded"}


@pytest.mark.parametrize("mode", ["raise", "nan"])
def test_a_failed_solve_applies_the_shifted_previous_plan(model, mode):
    ctrl = NmpcController(model, NmpcConfig(opacity_weight=1.0, max_solve_time=10.0))
    out = NeuralEnginePlant(model, 0.1, ctrl.steady_pump(1000.0)).reset()
    y = {s: float(getattr(out, s)) for s in ("speed", "intake_pressure", "airflow", "opacity")}
    first = ctrl.step(y, 1000.0, 1.0)  # at rest: the loop starts at its reference
    assert not first.fallback
    plan = ctrl._plan.copy()
    good = ctrl._solvers
    ctrl._solvers = {True: _Broken(mode), False: _Broken(mode)}
    try:
        second = ctrl.step(y, 1400.0, 1.0)
        third = ctrl.step(y, 1400.0, 1.0)
    finally:
        ctrl._solvers = good
    assert second.fallback and third.fallback
    assert second.command == plan[1] and third.command == plan[2]
    assert ctrl.failures == 2 and math.isfinite(third.command)


def test_a_slow_solve_is_counted_and_falls_back(model):
    ctrl = NmpcController(model, NmpcConfig(max_solve_time=1e-9))
    y = {"speed": 1000.0, "intake_pressure": 110.0, "airflow": 0.1, "opacity": 1.0}
    s = ctrl.step(y, 1400.0, 1.0)
    assert s.fallback and "slow" in s.status and ctrl.slow == 1
    assert s.command == ctrl.config.init_command  # no plan yet: hold the start command


def test_tracks_a_step_on_the_neural_plant_and_the_weight_cuts_smoke(model):
    profile = _step_profile()
    results = {}
    for w in (0.0, 10.0):
        ctrl = NmpcController(model, NmpcConfig(opacity_weight=w))
        t0 = ctrl.steady_pump(1000.0)
        # what is tested is the control, not the timing of a loaded machine: no deadline
        ctrl = NmpcController(model, NmpcConfig(opacity_weight=w, init_command=t0,
                                                max_solve_time=10.0))
        run = run_closed_loop(NeuralEnginePlant(model, 0.1, t0), ctrl, profile)
        results[w] = closed_loop_metrics(run, 0.1)
        assert abs(run["speed"][-1] - 1400.0) < 5.0
        assert ctrl.failures + ctrl.slow == 0
    assert results[10.0]["opacity_excess"] < 0.2 * results[0.0]["opacity_excess"]
    assert results[0.0]["speed_rmse_transient"] < results[10.0]["speed_rmse_transient"]


def test_solvers_are_built_once_per_model_and_config(model):
    a = NmpcController(model, NmpcConfig(opacity_weight=1.0, max_solve_time=10.0))
    b = NmpcController(model, NmpcConfig(opacity_weight=5.0, max_solve_time=10.0))
    c = NmpcController(model, NmpcConfig(horizon=12, max_solve_time=10.0))
    assert a._solvers is b._solvers and a._solvers is not c._solvers
    assert b.opacity_weight == 5.0 and a.opacity_weight == 1.0
