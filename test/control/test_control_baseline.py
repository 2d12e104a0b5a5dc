import math

import numpy as np
import pytest

from diesel_ros.control.baseline import BaselineConfig, BaselineController, SmokeLimiterMap
from diesel_ros.control.errors import ControlConfigError, ControlInputError


def _bilinear_map():
    speeds, pressures = np.array([800.0, 1600.0, 2400.0]), np.array([100.0, 200.0, 300.0])
    table = np.array([[0.2 + 0.001 * p + 1e-4 * r + 1e-7 * r * p for p in pressures]
                      for r in speeds])
    return SmokeLimiterMap(speeds, pressures, table)


def test_bilinear_interpolation_is_exact_on_a_bilinear_function_and_clamps():
    m = _bilinear_map()
    assert m(1200.0, 150.0) == pytest.approx(0.2 + 0.15 + 0.12 + 1e-7 * 1200 * 150)
    assert m(100.0, 50.0) == pytest.approx(m(800.0, 100.0))  # clamped to the grid
    assert m(9000.0, 900.0) == pytest.approx(m(2400.0, 300.0))
    with pytest.raises(ControlConfigError):
        SmokeLimiterMap(np.array([1.0, 0.5]), np.array([1.0, 2.0]), np.zeros((2, 2)))


def test_command_is_min_of_governor_and_smoke_limit_without_windup():
    ctrl = BaselineController(BaselineConfig(kp=1e-3, ti=0.5), smoke_map=lambda r, p: 0.4)
    for _ in range(50):  # large error: smoke-limited the whole time
        assert ctrl.step(1000.0, 120.0, 2000.0) == pytest.approx(0.4)
    assert ctrl.limited
    integral = ctrl.integral
    assert integral <= 0.4 + 1e-12  # conditional integration: no windup past the limit
    # at the reference, the command leaves the limit at once (no wound-up integrator)
    assert ctrl.step(2000.0, 250.0, 2000.0) == pytest.approx(integral)


def test_reset_and_input_checks():
    ctrl = BaselineController(smoke_map=lambda r, p: 1.0)
    ctrl.step(1000.0, 120.0, 1100.0)
    ctrl.reset()
    assert ctrl.integral == ctrl.config.initial_integral
    with pytest.raises(ControlInputError):
        ctrl.step(math.nan, 120.0, 1000.0)
    with pytest.raises(ControlConfigError):
        BaselineConfig(kp=-1.0)


def test_tracks_a_first_order_plant_without_overshoot():
    ctrl = BaselineController(smoke_map=lambda r, p: 1.0)
    r = 1000.0
    trace = []
    for _ in range(100):
        t = ctrl.step(r, 150.0, 1500.0)
        r = 0.7 * r + 0.3 * (700.0 + 2000.0 * t)  # steady 700 + 2000 T rpm, tau ~ 0.3 s
        trace.append(r)
    assert abs(trace[-1] - 1500.0) < 1.0
    assert max(trace) < 1500.0 + 0.1 * 500.0  # little overshoot


def test_map_from_the_engine_pump():
    pump = pytest.importorskip("diesel_ros.engine.pump")
    m = SmokeLimiterMap.from_engine(lambda_min=1.2)
    for r, p in ((1000.0, 110.0), (1650.0, 185.0), (2000.0, 240.0)):
        exact = pump.smoke_limited_pump_position(r, p, lambda_min=1.2)
        assert m(r, p) == pytest.approx(exact, abs=0.01)
    assert m(1000.0, 200.0) > m(1000.0, 110.0)  # more boost, more fuel allowed
