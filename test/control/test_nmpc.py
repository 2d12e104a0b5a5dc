"""The NMPC on the shipped identified model: predictions, bounds, fallbacks, tracking,
its solver routes, and a lockstep result that no machine load changes."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from diesel_ros.control import closed_loop_metrics, nmpc, nmpc_codegen, run_closed_loop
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
    return NmpcController(model, NmpcConfig(opacity_weight=1.0))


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
                {"max_solve_time": 0.0}, {"max_solve_time": math.nan},
                {"init_command": 1.5}, {"solver": "snopt"}, {"qp_solver": "gurobi"}):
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
    ctrl = NmpcController(model, NmpcConfig(opacity_weight=1.0))
    out = NeuralEnginePlant(model, 0.1, ctrl.steady_pump(1000.0)).reset()
    y = {s: float(getattr(out, s)) for s in ("speed", "intake_pressure", "airflow", "opacity")}
    first = ctrl.step(y, 1000.0, 1.0)  # at rest: the loop starts at its reference
    assert not first.fallback
    plan = ctrl._plan.copy()
    good = ctrl._solvers
    ctrl._solvers = {True: _Broken(mode), False: _Broken(mode)}
    try:
        second = ctrl.step(y, 1400.0, 1.0)  # the step: the feedforward start alone
        third = ctrl.step(y, 1400.0, 1.0)  # both starts
    finally:
        ctrl._solvers = good
    assert second.fallback and third.fallback
    assert second.command == plan[1] and third.command == plan[2]
    assert ctrl.failures == 2 and math.isfinite(third.command)


def test_no_wall_clock_budget_unless_one_is_set(model, monkeypatch):
    """Without max_solve_time a sample that takes an hour of wall time is still used;
    with one (real time) it is replaced by the shifted plan and counted as slow."""
    clock = iter(np.arange(0.0, 1e6, 3600.0))
    monkeypatch.setattr(nmpc.time, "perf_counter", lambda: float(next(clock)))
    y = {"speed": 1000.0, "intake_pressure": 110.0, "airflow": 0.1, "opacity": 1.0}
    lockstep = NmpcController(model, NmpcConfig(opacity_weight=1.0))
    assert lockstep.config.max_solve_time is None
    s = lockstep.step(y, 1400.0, 1.0)
    assert not s.fallback and lockstep.slow == 0 and s.solve_ms == pytest.approx(3.6e6)
    realtime = NmpcController(model, NmpcConfig(opacity_weight=1.0, max_solve_time=0.1))
    s = realtime.step(y, 1400.0, 1.0)
    assert s.fallback and realtime.slow == 1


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
        ctrl = NmpcController(model, NmpcConfig(opacity_weight=w, init_command=t0))
        run = run_closed_loop(NeuralEnginePlant(model, 0.1, t0), ctrl, profile)
        results[w] = closed_loop_metrics(run, 0.1)
        assert abs(run["speed"][-1] - 1400.0) < 5.0
        assert ctrl.failures + ctrl.slow == 0
    assert results[10.0]["opacity_excess"] < 0.2 * results[0.0]["opacity_excess"]
    assert results[0.0]["speed_rmse_transient"] < results[10.0]["speed_rmse_transient"]


def test_solvers_are_built_once_per_model_and_config(model):
    a = NmpcController(model, NmpcConfig(opacity_weight=1.0))
    b = NmpcController(model, NmpcConfig(opacity_weight=5.0))
    c = NmpcController(model, NmpcConfig(horizon=12, codegen=False))
    assert a._solvers is b._solvers and a._solvers is not c._solvers
    assert b.opacity_weight == 5.0 and a.opacity_weight == 1.0


def _step_run(model, weight: float = 3.0, **config):
    """A 1000 -> 1400 rpm step on the neural plant: (commands, controller)."""
    probe = NmpcController(model, NmpcConfig(opacity_weight=weight, codegen=False))
    t0 = probe.steady_pump(1000.0)
    ctrl = NmpcController(model, NmpcConfig(opacity_weight=weight, init_command=t0, **config))
    run = run_closed_loop(NeuralEnginePlant(model, 0.1, t0), ctrl, _step_profile(), 40)
    return run["pump_position"], ctrl


@pytest.mark.parametrize(("weight", "max_iter"), [(0.0, 50), (3.0, 300)])
def test_the_sqp_and_ipopt_routes_find_the_same_plans(model, weight, max_iter):
    """The same problem, two solvers: the same closed loop, to the solvers' tolerances.

    At w_Op = 3 IPOPT needs more than its default 50 iterations at the step; with 50 it
    keeps an unconverged iterate, and which plan that is follows the model's last bits
    (0.107 pump units from the SQP's after the model was regenerated with weights equal
    to round-off, within 5e-3 before). Converged, the two agree to 1e-5.
    """
    sqp, a = _step_run(model, weight, solver="sqp", codegen=False)
    ipopt, b = _step_run(model, weight, solver="ipopt", codegen=False, max_iter=max_iter)
    assert a.route == "sqp-daqp-sx" and b.route == "ipopt-sx"
    assert a.failures + b.failures == 0 and a.inexact == 0
    np.testing.assert_allclose(sqp, ipopt, rtol=0, atol=1e-5)


def test_compiled_functions_give_the_sx_results(model):
    """Code generation changes the speed, not the plans (where a compiler exists)."""
    if nmpc_codegen.compiler() is None:
        pytest.skip("no C compiler")
    compiled, a = _step_run(model)
    sx, b = _step_run(model, codegen=False)
    assert a.route == "sqp-daqp-codegen" and b.route == "sqp-daqp-sx"
    np.testing.assert_allclose(compiled, sx, rtol=0, atol=1e-9)
    assert any(nmpc_codegen.cache_directory().glob("nmpc_sqpmethod_*.so"))


def test_without_a_compiler_the_sx_functions_are_used(model, monkeypatch, tmp_path, caplog):
    monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    monkeypatch.setenv("DIESEL_ROS_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setattr(nmpc, "_BUILT", {})
    monkeypatch.setattr(nmpc_codegen, "_WARNED", set())
    commands, ctrl = _step_run(model)
    assert ctrl.route == "sqp-daqp-sx" and ctrl.failures == 0
    assert "no C compiler" in caplog.text and not (tmp_path / "cache").exists()
    assert np.all((commands >= 0) & (commands <= 1))


def test_a_broken_cached_library_is_rebuilt_or_skipped(model, monkeypatch, tmp_path):
    """A damaged file in the cache never breaks the controller: SX now, rebuilt later."""
    monkeypatch.setenv("DIESEL_ROS_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(nmpc, "_BUILT", {})
    ctrl = NmpcController(model, NmpcConfig(horizon=6, codegen=False))
    solver = ctrl._solvers[False]
    lib = nmpc_codegen.compiled_library(solver, "sqpmethod") if nmpc_codegen.compiler() else None
    if lib is None:
        pytest.skip("no C compiler")
    lib.write_bytes(b"not a library")
    loaded, ok = nmpc_codegen.load("nmpc", "sqpmethod", solver, {})
    assert loaded is solver and not ok and not lib.exists()


HOG = "import time\nend = time.time() + 120\nwhile time.time() < end:\n    pass\n"


def test_lockstep_loop_is_the_same_beside_a_cpu_hog(tmp_path):
    """The lockstep NMPC loop, quiet and with a busy process per core beside it: the same
    figures, although max_solve_time (2 ms) is below many of its solves under load."""
    from diesel_ros.system.loop import LoopSpec, at_rest, load_profile, run_loop

    yaml = tmp_path / "step.yaml"
    yaml.write_text("initial_speed: 1000\nsegments:\n  - {hold: 0.5}\n  - {step: 1400, hold: 2}\n"
                    "opacity: {limit: 1.0}\n")
    profile = load_profile(str(yaml))

    def run() -> dict[str, np.ndarray]:
        spec = LoopSpec(n_samples=profile.n_samples, controller="nmpc", plant="neural",
                        model=MODEL, opacity_weight=3.0, profile_file=str(yaml),
                        **at_rest(profile, "nmpc"))
        spec.controller_params["max_solve_time"] = 0.002
        return run_loop(spec).signals

    quiet = run()
    hogs = [subprocess.Popen([sys.executable, "-c", HOG]) for _ in range(2)]
    try:
        busy = run()
    finally:
        for h in hogs:
            h.kill()
            h.wait()
    for name in ("speed", "opacity", "pump_position"):
        np.testing.assert_allclose(busy[name], quiet[name], rtol=1e-12, atol=0)


def test_the_loop_gives_the_nmpc_the_engines_mode():
    """The NMPC's budget follows the engine's pacing wherever a loop is described."""
    from diesel_ros.system.loop import LoopSpec, loop_parameters

    for mode in ("lockstep", "realtime"):
        params = loop_parameters(LoopSpec(controller="nmpc", model=MODEL, mode=mode,
                                          n_samples=10))
        assert params["nmpc"]["mode"] == mode == params["engine"]["mode"]


def test_applied_puts_the_plants_command_in_the_history(model):
    """A shadow NMPC labelling another controller's states predicts from what was applied."""
    a, b = (NmpcController(model, NmpcConfig(opacity_weight=1.0)) for _ in range(2))
    with pytest.raises(ControlInputError, match="before the first step"):
        a.applied(0.3)
    y0 = {"speed": 1000.0, "intake_pressure": 120.0, "airflow": 0.1, "opacity": 1.0}
    y1 = {**y0, "speed": 1010.0}
    own = a.step(y0, 1400.0, 1.0).command
    assert b.step(y0, 1400.0, 1.0).command == own
    other = 0.05 if own > 0.5 else 0.95
    a.applied(other)
    assert a.command == other
    for bad in (1.5, -0.1, math.nan):
        with pytest.raises(ControlInputError):
            a.applied(bad)
    a.step(y1, 1400.0, 1.0)
    b.step(y1, 1400.0, 1.0)
    plan = np.full(a.horizon, 0.5)
    # T(k) in the history is the applied command: the predictions from k+1 on differ...
    assert not np.allclose(a.predict(plan)["speed"], b.predict(plan)["speed"])
    # ...and equal those of an NMPC that applied the same command itself
    c = NmpcController(model, NmpcConfig(opacity_weight=1.0))
    c.step(y0, 1400.0, 1.0)
    c.applied(other)
    c.step(y1, 1400.0, 1.0)
    np.testing.assert_allclose(a.predict(plan)["speed"], c.predict(plan)["speed"])
