"""Pump map, governors and the smoke limiter the baseline controller builds on."""

from __future__ import annotations

import itertools
import math

import pytest

from diesel_ros.engine import (
    EngineConfig,
    VirtualEngine,
    fuel_mass_flow,
    injected_fuel,
    smoke_limited_pump_position,
)
from diesel_ros.engine.pump import RPM_TO_RAD_S, make_fuel_law


def test_fuel_mass_flow_is_eq_3_of_the_pump_map() -> None:
    # 75 mg per cycle and cylinder, 6 cylinders, one injection every 2 revolutions
    expected = 75e-6 * 6 * (1500.0 / 120.0)
    assert fuel_mass_flow(0.5, 1500.0, 150.0) == pytest.approx(expected)
    assert fuel_mass_flow(0.5, 1500.0, 150.0, n_cyl=4) == pytest.approx(expected * 4 / 6)
    assert fuel_mass_flow(0.0, 1500.0, 150.0) == 0.0


def test_governors_shape_the_injected_fuel() -> None:
    cfg = EngineConfig()
    assert injected_fuel(0.4, 1500.0, cfg) == pytest.approx(60.0)  # pump map
    assert injected_fuel(0.0, 800.0, cfg) == pytest.approx(0.5 * 50.0)  # low idle
    assert injected_fuel(1.0, 2550.0, cfg) == pytest.approx(75.0)  # max-speed cut
    assert injected_fuel(1.0, 2700.0, cfg) == 0.0
    assert injected_fuel(0.0, 0.0, cfg) <= cfg.u_f_max  # the rack stops at full travel


def test_fast_fuel_law_equals_injected_fuel() -> None:
    cfg = EngineConfig()
    law = make_fuel_law(cfg)
    for t, rpm in itertools.product((0.0, 0.05, 0.3, 0.8, 1.0), range(0, 2801, 50)):
        assert law(t, rpm * RPM_TO_RAD_S) == pytest.approx(injected_fuel(t, rpm, cfg), abs=1e-12)


@pytest.fixture(scope="module")
def engine() -> VirtualEngine:
    return VirtualEngine()


@pytest.mark.parametrize("pump_position", [0.3, 0.5, 0.7])
def test_smoke_limit_reproduces_a_steady_lambda(
    engine: VirtualEngine, pump_position: float
) -> None:
    """At a steady state, asking for that state's lambda gives back its pump position."""
    out = engine.steady_state(pump_position)
    lam = engine.steady_operating_point(pump_position).lambda_
    t_max = smoke_limited_pump_position(out.speed, out.intake_pressure, lambda_min=lam)
    assert t_max == pytest.approx(pump_position, rel=1e-9)


@pytest.mark.parametrize("pump_position", [0.2, 0.3, 0.4])
def test_smoke_limit_gives_lambda_min(pump_position: float) -> None:
    """Applying the limiter's T at a steady (speed, boost) gives lambda == lambda_min."""
    engine = VirtualEngine(EngineConfig(initial_pump_position=pump_position))
    out = engine.true_output  # sample 0: the steady state of pump_position
    t_max = smoke_limited_pump_position(out.speed, out.intake_pressure, lambda_min=1.2)
    assert pump_position < t_max < 1.0
    assert engine.lambda_at(t_max) == pytest.approx(1.2, rel=1e-9)


def test_smoke_limit_is_clipped_to_full_travel() -> None:
    assert smoke_limited_pump_position(800.0, 350.0, lambda_min=0.2) == 1.0
    assert smoke_limited_pump_position(0.0, 100.0) == 0.0
    assert 0.0 <= smoke_limited_pump_position(2500.0, 80.9) <= 1.0
    # more boost, more air, more fuel allowed
    assert smoke_limited_pump_position(1500.0, 200.0) > smoke_limited_pump_position(1500.0, 120.0)
    with pytest.raises(ValueError, match="lambda_min"):
        smoke_limited_pump_position(1500.0, 150.0, lambda_min=0.0)
    assert math.isfinite(
        smoke_limited_pump_position(1500.0, 150.0, config=EngineConfig(u_f_max=80))
    )
