import numpy as np
import pytest
from control_fakes import LinearPlant

from diesel_ros.control.baseline import BaselineController
from diesel_ros.control.metrics import (
    closed_loop_metrics,
    opacity_excess,
    opacity_peak,
    speed_rmse,
    speed_rmse_transient,
)
from diesel_ros.control.runner import run_closed_loop
from diesel_ros.signals.reference import ReferenceProfile


def test_metric_definitions():
    ref = np.array([1000.0] * 5 + [1600.0] * 10)
    speed = ref.copy()
    speed[5:8] = [1200.0, 1400.0, 1550.0]
    speed[0] = 990.0
    assert speed_rmse(speed, ref) == pytest.approx(np.sqrt((100 + 400**2 + 200**2 + 50**2) / 15))
    # transient: the rising sample 5 and 0.2 s (2 samples) after it
    assert speed_rmse_transient(speed, ref, 0.1, settle=0.2) == pytest.approx(
        np.sqrt((400**2 + 200**2 + 50**2) / 3))
    op = np.array([0.0, 5.0, 2.0, 0.5])
    assert opacity_peak(op) == 5.0
    assert opacity_excess(op, np.full(4, 1.0), 0.1) == pytest.approx((4.0 + 1.0) * 0.1)


def test_runner_aligns_commands_outputs_and_references():
    profile = ReferenceProfile.from_dict(
        {"initial_speed": 1200, "segments": [{"hold": 1}, {"step": 1300, "hold": 1}]})
    plant = LinearPlant()
    run = run_closed_loop(plant, BaselineController(smoke_map=lambda r, p: 1.0), profile)
    n = profile.n_samples
    assert all(len(v) == n for v in run.values())
    np.testing.assert_allclose(run["time"], np.arange(n) * 0.1)
    # speed(k+1) is the plant's answer to pump_position(k)
    expected = 0.8 * run["speed"][:-1] + 300.0 * run["pump_position"][:-1] + 120.0
    np.testing.assert_allclose(run["speed"][1:], expected)
    assert run["speed_ref"][10] == 1300.0 and run["speed_ref"][9] == 1200.0
    m = closed_loop_metrics(run, 0.1)
    assert set(m) == {"speed_rmse", "speed_rmse_transient", "opacity_peak", "opacity_excess"}
