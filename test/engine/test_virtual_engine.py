"""The virtual engine as a plant: operating range, transients, balances, determinism."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from diesel_ros.engine import (
    EngineConfig,
    EngineInputError,
    EngineParams,
    PlantOutput,
    VirtualEngine,
)

PARAMS = EngineParams()
T_GRID = [i / 10 for i in range(11)]
NOISY = EngineConfig(
    noise_speed=5.0,
    noise_intake_pressure=1.0,
    noise_airflow=0.002,
    noise_fuel_flow=1e-5,
    noise_opacity=0.5,
    noise_seed=7,
)


@pytest.fixture(scope="module")
def engine() -> VirtualEngine:
    return VirtualEngine()


def _run(engine: VirtualEngine, pumps: list[float]) -> np.ndarray:
    return np.array([engine.step(t).as_tuple() for t in pumps])


def test_is_a_plant(engine: VirtualEngine) -> None:
    assert engine.sample_time == 0.1
    first = engine.reset()
    assert isinstance(first, PlantOutput)
    assert isinstance(engine.step(0.3), PlantOutput)
    assert (engine.sample_index, engine.time) == (1, pytest.approx(0.1))


def test_reset_starts_at_rest_at_the_initial_pump_position(engine: VirtualEngine) -> None:
    first = engine.reset()
    assert first == engine.steady_state(0.3)
    assert first.speed == pytest.approx(1387.5, abs=1.0)  # docs/ENGINE.md: 1390 rpm
    assert first.intake_pressure == pytest.approx(141.3, abs=0.5)  # 141 kPa
    held = _run(engine, [0.3] * 20)
    assert np.allclose(held, first.as_tuple(), rtol=1e-7, atol=1e-9)


@pytest.mark.parametrize("pump_position", T_GRID)
def test_steady_states_lie_in_the_published_envelope(
    engine: VirtualEngine, pump_position: float
) -> None:
    out = engine.steady_state(pump_position)
    op = engine.steady_operating_point(pump_position)
    assert all(math.isfinite(v) for v in out.as_tuple())
    assert PARAMS.speed_min_rpm <= out.speed <= PARAMS.speed_max_rpm
    assert PARAMS.p_im_min <= out.intake_pressure * 1e3 <= PARAMS.p_im_max
    p_em = engine.steady_model_state(pump_position).p_em
    assert p_em == pytest.approx(PARAMS.p_es / op.pi_t)
    assert PARAMS.p_em_min <= p_em <= PARAMS.p_em_max
    assert PARAMS.bsr_min <= op.bsr <= PARAMS.bsr_max
    assert op.lambda_ > 1.2  # steady running never smokes beyond the limit


def test_steady_map_is_monotone_and_boost_limited(engine: VirtualEngine) -> None:
    table = [engine.steady_state(t) for t in T_GRID]
    speeds = [o.speed for o in table]
    assert all(b >= a - 1e-6 for a, b in itertools.pairwise(speeds))
    assert speeds[-1] > speeds[5] + 500.0
    w_tc = [engine.steady_model_state(t).w_tc for t in T_GRID]
    assert max(w_tc) <= PARAMS.w_tc_max and min(w_tc) >= PARAMS.w_tc_min
    assert engine.steady_operating_point(1.0).u_wg > 0.0  # the limiter is at work
    assert engine.steady_operating_point(0.5).u_wg == 0.0  # and idle below its limit


def test_without_the_boost_limiter_high_fuel_leaves_the_envelope() -> None:
    closed = VirtualEngine(EngineConfig(wastegate_enabled=False))
    assert closed.steady_state(1.0).intake_pressure * 1e3 > PARAMS.p_im_max


@pytest.mark.parametrize("pump_position", [0.0, 0.3, 0.8, 1.0])
def test_steady_mass_balance(engine: VirtualEngine, pump_position: float) -> None:
    op = engine.steady_operating_point(pump_position)
    assert op.mdot_c == pytest.approx(op.mdot_ci, rel=1e-9)
    assert op.mdot_ci + op.mdot_f == pytest.approx(op.mdot_t + op.mdot_wg, rel=1e-9)
    assert op.power_t == pytest.approx(op.power_c, rel=1e-9)
    assert op.torque == pytest.approx(op.load_torque, rel=1e-9, abs=1e-9)


def test_fast_pump_step_makes_a_delayed_smoke_puff() -> None:
    """T 0.3 -> 0.8: lambda drops below the smoke limit at once, opacity d = 4 samples later."""
    engine = VirtualEngine()
    engine.reset()
    before = _run(engine, [0.3] * 5)
    k0 = engine.sample_index  # T(k0) = 0.8 is the first new command
    lambdas, opacity = [], []
    for _ in range(30):
        opacity.append(engine.step(0.8).opacity)
        lambdas.append(engine.lambda_)
    assert min(lambdas) < 1.2
    assert lambdas[0] < 1.0  # fuel acts at once, air lags with the boost
    base = before[-1, 4]
    peak = max(opacity)
    assert peak > base + 20.0
    onset = next(i for i, op in enumerate(opacity) if op - base > 0.05 * (peak - base))
    assert onset + 1 == 4  # opacity[i] is sample k0 + 1 + i: delay d = 4 samples
    assert all(op == pytest.approx(base, abs=1e-9) for op in opacity[:3])
    assert opacity.index(peak) + 1 > 4  # the peak follows the onset
    assert opacity[-1] < 1.0  # and the puff clears once boost has built up
    assert engine.time == pytest.approx((k0 + 30) * 0.1)


def test_default_step_agrees_with_a_much_finer_one() -> None:
    pumps = [0.8] * 10 + [0.1] * 10 + [1.0] * 5
    coarse = VirtualEngine()
    fine = VirtualEngine(EngineConfig(integrator_step=0.0002))
    a, b = _run(coarse, pumps), _run(fine, pumps)
    scale = np.abs(b).max(axis=0)
    assert np.max(np.abs(a - b) / scale) < 1e-4
    assert np.allclose(coarse.state, fine.state, rtol=1e-5)


def test_same_seed_same_noise_other_seed_other_noise() -> None:
    pumps = [0.5] * 10
    a = VirtualEngine(NOISY)
    b = VirtualEngine(NOISY)
    ra, rb = _run(a, pumps), _run(b, pumps)
    assert np.array_equal(ra, rb)
    b.reset(seed=8)
    rc = _run(b, pumps)
    assert not np.array_equal(ra, rc)
    assert np.array_equal(a.true_output.as_tuple(), b.true_output.as_tuple())
    b.reset(seed=8)
    assert np.array_equal(_run(b, pumps), rc)  # reset(seed) restarts the noise


def test_noise_touches_outputs_only() -> None:
    pumps = [0.2] * 5 + [0.7] * 10
    clean, noisy = VirtualEngine(), VirtualEngine(NOISY)
    r_clean = _run(clean, pumps)
    r_noisy = _run(noisy, pumps)
    assert noisy.state == clean.state
    assert noisy.true_output == clean.true_output
    residual = r_noisy - r_clean
    assert np.all(residual.std(axis=0) > 0.0)
    assert abs(residual[:, 0]).max() < 5 * 5.0  # std 5 rpm


def test_zero_noise_is_exactly_repeatable() -> None:
    pumps = list(np.random.default_rng(3).uniform(0, 1, 30))
    a, b = VirtualEngine(), VirtualEngine()
    ra = _run(a, pumps)
    assert np.array_equal(ra, _run(b, pumps))
    a.reset(seed=123)
    assert np.array_equal(ra, _run(a, pumps))
    assert a.true_output == PlantOutput(*ra[-1])


def test_every_pump_position_gives_finite_outputs() -> None:
    engine = VirtualEngine()
    pumps = [*T_GRID, *T_GRID[::-1], 1.0, 0.0, 1.0, 0.0]
    out = _run(engine, pumps)
    assert np.all(np.isfinite(out))
    assert engine.clamped_count == 0


def test_out_of_range_pump_positions_are_clamped_and_counted() -> None:
    clamped, reference = VirtualEngine(), VirtualEngine()
    a = _run(clamped, [1.7, 1.7, -0.5, 3.0])
    b = _run(reference, [1.0, 1.0, 0.0, 1.0])
    assert np.array_equal(a, b)
    assert clamped.clamped_count == 4 and clamped.pump_position == 1.0
    clamped.reset()
    assert clamped.clamped_count == 0


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, "0.5", None, True])
def test_non_finite_pump_position_raises(bad: object) -> None:
    engine = VirtualEngine()
    engine.step(0.4)
    state = engine.state
    with pytest.raises(EngineInputError, match="pump position"):
        engine.step(bad)  # type: ignore[arg-type]
    assert engine.state == state and engine.sample_index == 1


def test_load_changes_and_steps() -> None:
    engine = VirtualEngine()
    base = engine.steady_state(0.5).speed
    engine.set_load(a=200.0)
    assert engine.load == (200.0, 0.0, 0.0175)
    assert engine.steady_state(0.5).speed < base - 50.0
    assert engine.load_torque(1000.0) == pytest.approx(200.0 + 0.0175 * (1000 * math.pi / 30) ** 2)
    engine.reset()
    assert engine.load == (0.0, 0.0, 0.0175)
    with pytest.raises(EngineInputError):
        engine.set_load(c=math.nan)

    stepped = VirtualEngine(EngineConfig(load_steps=((1.0, 300.0),)))
    speeds = _run(stepped, [0.3] * 20)[:, 0]
    assert np.allclose(speeds[:10], speeds[0])  # samples 1..10: before the step at 1 s
    assert speeds[-1] < speeds[9] - 50.0
    assert stepped.load == (300.0, 0.0, 0.0175)


def test_steady_state_query_leaves_the_engine_alone() -> None:
    engine = VirtualEngine()
    engine.step(0.6)
    state, index = engine.state, engine.sample_index
    engine.steady_state(0.9)
    assert engine.state == state and engine.sample_index == index


def test_other_sample_times_keep_the_same_physics() -> None:
    fast = VirtualEngine(EngineConfig(sample_time=0.05))
    slow = VirtualEngine()
    a = _run(fast, [0.7] * 20)[1::2]
    b = _run(slow, [0.7] * 10)
    assert np.allclose(a[:, :4], b[:, :4], rtol=1e-6)
