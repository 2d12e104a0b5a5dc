"""Closed loops on the physics engine (skipped until diesel_ros.engine imports)."""

import numpy as np
import pytest

engine = pytest.importorskip("diesel_ros.engine")

from diesel_ros.benchmarks.control_step import bench_control_step  # noqa: E402
from diesel_ros.control import (  # noqa: E402
    BaselineController,
    ControllerConfig,
    NeuralController,
    NeuralDirectModel,
    closed_loop_metrics,
    fit_surrogate,
    run_closed_loop,
    train_online,
)
from diesel_ros.signals.reference import ReferenceProfile  # noqa: E402

PROFILE = ReferenceProfile.from_dict({
    "initial_speed": 1000, "segments": [{"hold": 2}, {"step": 1400, "hold": 3}]})


def _engine():
    return engine.VirtualEngine(engine.EngineConfig(initial_pump_position=0.17))


def _record(n=500, seed=3):
    plant, rng = _engine(), np.random.default_rng(seed)
    y, out = plant.reset(), {s: [] for s in ("pump_position", "speed", "airflow", "opacity")}
    t = 0.3
    for k in range(n):
        if k % 8 == 0:
            t = float(rng.uniform(0.05, 0.9))
        for s in ("speed", "airflow", "opacity"):
            out[s].append(getattr(y, s))
        out["pump_position"].append(t)
        y = plant.step(t)
    return {s: np.array(v) for s, v in out.items()}


def test_baseline_governs_the_engine_below_the_smoke_limit():
    run = run_closed_loop(_engine(), BaselineController(), PROFILE)
    assert abs(run["speed"][-1] - 1400.0) < 5.0
    m = closed_loop_metrics(run, 0.1)
    assert m["speed_rmse"] < 100.0


def test_neural_controller_learns_on_the_engine_with_a_surrogate_model():
    direct = NeuralDirectModel(fit_surrogate(_record(1500), delay=4, hidden=20))
    metrics = {}
    for eta in (0.0, 0.8):
        ctrl = NeuralController(direct, ControllerConfig(eta_op=eta))
        last = train_online(_engine(), ctrl, PROFILE, passes=2)[-1]
        assert np.all(np.isfinite(last["pump_position"])) and ctrl.skipped_updates == 0
        assert {"speed_error_sq", "trace_p", "opacity_predicted"} <= set(last)
        metrics[eta] = closed_loop_metrics(last, 0.1)
        if eta == 0.0:
            assert abs(last["speed"][-1] - 1400.0) < 10.0  # tracks without the constraint
    # the paper's trade-off: weighting the opacity lowers it and costs speed tracking
    assert metrics[0.8]["opacity_excess"] < metrics[0.0]["opacity_excess"]
    assert metrics[0.8]["speed_rmse_transient"] > metrics[0.0]["speed_rmse_transient"]


def test_bench_reports_both_timings():
    out = bench_control_step(n_samples=50, warmup=5)
    assert out["n_weights"] == 71
    assert out["controller_us_median"] > 0 and out["bare_eq21_us_median"] > 0
