"""The opacity assumption: logistic smoke curve, lag and transport delay."""

from __future__ import annotations

import math

import pytest

from diesel_ros.engine import EngineConfig
from diesel_ros.engine.opacity import Opacimeter, steady_state_opacity


def test_smoke_curve() -> None:
    assert steady_state_opacity(1.25, 60.0, 1.25, 0.05) == pytest.approx(30.0)
    assert steady_state_opacity(0.9, 60.0, 1.25, 0.05) == pytest.approx(60.0, rel=1e-3)
    assert steady_state_opacity(2.5, 60.0, 1.25, 0.05) < 1e-9
    assert steady_state_opacity(math.inf, 60.0, 1.25, 0.05) == 0.0  # no fuel, no overflow
    assert steady_state_opacity(1e6, 60.0, 1.25, 0.05) == 0.0


def test_lag_and_delay_of_a_lambda_step() -> None:
    cfg = EngineConfig(opacity_lag=0.2, opacity_delay=0.3)
    step = 0.002
    meter = Opacimeter(cfg, step)
    assert meter.delay_steps == 150
    meter.reset(2.5)
    readings = []
    for _ in range(400):
        meter.update(0.9, 0.9)
        readings.append(meter.reading)
    assert readings[148] == pytest.approx(0.0, abs=1e-9)  # still in transit
    rise = meter.steady(0.9)
    # one lag time after the delay: 63 %
    assert readings[149 + 100] == pytest.approx(rise * (1 - math.exp(-1)), rel=1e-6)


def test_zero_lag_and_delay_pass_straight_through() -> None:
    meter = Opacimeter(EngineConfig(opacity_lag=0.0, opacity_delay=0.0), 0.002)
    meter.reset(2.0)
    meter.update(2.0, 1.0)
    assert meter.reading == pytest.approx(meter.steady(1.0))
