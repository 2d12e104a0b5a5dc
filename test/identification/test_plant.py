"""NeuralEnginePlant: the identified model behind the Plant protocol."""

from __future__ import annotations

import math

import numpy as np
import pytest
from ident_synthetic import known_engine_model

from diesel_ros.engine.plant import PlantOutput
from diesel_ros.identification import DieselEngineModel, IdentificationError, NeuralEnginePlant


def _finite(out: PlantOutput) -> bool:
    return all(math.isfinite(v) for v in out.as_tuple())


def test_reset_starts_at_the_steady_state():
    plant = NeuralEnginePlant(known_engine_model(), 0.1, 0.4)
    first = plant.reset()
    assert plant.settled and _finite(first)
    held = [plant.step(0.4) for _ in range(20)]
    for out in held:
        np.testing.assert_allclose(out.as_tuple(), first.as_tuple(), rtol=1e-6, atol=1e-6)
    assert plant.sample_time == 0.1


def test_outputs_stay_finite_and_bad_inputs_are_counted():
    plant = NeuralEnginePlant(known_engine_model(), 0.1, 0.3)
    plant.reset()
    rng = np.random.default_rng(0)
    for T in rng.uniform(0.0, 1.0, 300):
        assert _finite(plant.step(float(T)))
    assert plant.clamped_inputs == 0
    for T in (-5.0, 7.0, float("nan"), float("inf"), 1e300):
        assert _finite(plant.step(T))
    assert plant.clamped_inputs == 5
    limits = known_engine_model().signal_ranges["speed"]
    span = limits[1] - limits[0]
    for _ in range(50):
        out = plant.step(1.0)
        assert limits[0] - 0.1 * span <= out.speed <= limits[1] + 0.1 * span
    assert out.fuel_flow > 0


def test_a_model_without_signal_ranges_still_gives_a_bounded_plant():
    model = known_engine_model()
    bare = DieselEngineModel(list(model.submodels.values()), 0.1)
    plant = NeuralEnginePlant(bare, 0.1, 0.5)
    assert _finite(plant.reset()) and plant.settled
    for T in (0.0, 1.0, 0.2, -1.0):
        assert _finite(plant.step(T))


def test_sample_time_and_pump_position_are_checked():
    with pytest.raises(IdentificationError, match="sample_time"):
        NeuralEnginePlant(known_engine_model(), 0.05, 0.3)
    with pytest.raises(IdentificationError, match="initial_pump_position"):
        NeuralEnginePlant(known_engine_model(), 0.1, 1.5)


def test_limits_never_reach_beyond_what_the_outputs_can_physically_be():
    model = known_engine_model()
    lo, hi = model.signal_ranges["opacity"]
    wide = DieselEngineModel(list(model.submodels.values()), 0.1,
                             signal_ranges={**model.signal_ranges, "opacity": (0.0, 99.0)})
    limits = wide.output_limits(0.1)
    assert limits["opacity"] == (0.0, 100.0)  # the 10 % margin is cut on both sides
    assert limits["speed"] == model.output_limits(0.1)["speed"]  # no physical entry
    assert model.output_limits(0.1)["opacity"][0] == max(lo - 0.1 * (hi - lo), 0.0)


def test_the_shipped_model_holds_a_steady_opacity_where_it_once_cycled():
    """At 1 200 rpm the shipped opacity network, unclipped below 0 %, cycled -6 % / +23 %."""
    from diesel_ros.identification import load_model
    from diesel_ros.system.loop import pump_for_speed
    from diesel_ros.system.share import default_model

    model = load_model(default_model())
    for speed in (1170.0, 1200.0, 1240.0):
        T = pump_for_speed(speed, 0.1)
        plant = NeuralEnginePlant(model, 0.1, T)
        tail = [plant.step(T).opacity for _ in range(200)][-40:]
        assert min(tail) >= 0.0
        assert max(tail) - min(tail) < 1.0, (speed, min(tail), max(tail))
