"""The compiled sample step: the very model functions, compiled, giving the same bits."""

from __future__ import annotations

import itertools
import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from diesel_ros.engine import EngineConfig, EngineParams, VirtualEngine, integrator
from diesel_ros.engine.mvem import closed_wastegate, model_constants, proportional_wastegate
from diesel_ros.engine.opacity import Opacimeter
from diesel_ros.engine.pump import fuel_constants, make_fuel_law

RPM = math.pi / 30.0


def test_numba_compiles_the_sample_step() -> None:
    """numba is a requirement: without it the engine silently runs ten times slower."""
    assert integrator.COMPILED


@pytest.mark.parametrize("wastegate", [True, False])
def test_compiled_derivatives_equal_the_interpreted_model(wastegate: bool) -> None:
    """Bit for bit over states on and off the map: zero flow, stall, Pi_t >= 1, no fuel."""
    cfg = EngineConfig()
    limits = (300e3, 30e3) if wastegate else (math.inf, 1.0)
    law = proportional_wastegate(*limits) if wastegate else closed_wastegate
    from diesel_ros.engine.mvem import build_rhs

    rhs = build_rhs(EngineParams(), make_fuel_law(cfg), law)
    k, f = model_constants(EngineParams()), fuel_constants(cfg)
    states = itertools.product(
        (0.0, 0.5, 90.0, 250.0), (50e3, 101e3, 250e3, 400e3), (80e3, 101e3, 150e3, 400e3),
        (0.0, 2000.0, 9000.0),
    )
    checked = 0
    for (w, p_im, p_em, w_tc), pump in itertools.product(states, (0.0, 0.4, 1.0)):
        args = (w, p_im, p_em, w_tc, pump, 5.0, 0.01, 0.0175)
        compiled = integrator._derivatives(*args, k, f, *limits)
        assert compiled == rhs(*args), args  # tuples of floats: exact equality
        checked += 1
    assert checked == 4 * 4 * 4 * 3 * 3


_RUN = """
import json, sys
from diesel_ros.engine import EngineConfig, VirtualEngine, integrator
engine = VirtualEngine(EngineConfig(noise_speed=3.0, noise_opacity=0.5, noise_seed=7))
out = [engine.reset()] + [engine.step(t) for t in json.loads(sys.argv[1])]
print(json.dumps([integrator.COMPILED, [list(o.as_dict().values()) for o in out]]))
"""


def test_interpreted_engine_gives_the_same_samples() -> None:
    """``DIESEL_ROS_JIT=0`` (a debugger's view) runs the same code: same samples, bit for bit."""
    pumps = [0.3, 0.3, 0.8, 0.8, 0.8, 0.05, 1.2, -0.1, 0.5, 0.5] * 3
    env = dict(os.environ, DIESEL_ROS_JIT="0")
    done = subprocess.run([sys.executable, "-c", _RUN, json.dumps(pumps)], env=env,
                          capture_output=True, text=True, timeout=120, check=True)
    compiled_flag, interpreted = json.loads(done.stdout.strip().splitlines()[-1])
    assert compiled_flag is False
    engine = VirtualEngine(EngineConfig(noise_speed=3.0, noise_opacity=0.5, noise_seed=7))
    here = [engine.reset()] + [engine.step(t) for t in pumps]
    assert interpreted == [list(o.as_dict().values()) for o in here]


def test_lag_from_the_integrator_goes_through_the_delay_line() -> None:
    """Lag values the integrator computes reach the reading ``delay_steps`` sub-steps later."""
    cfg = EngineConfig()
    engine = VirtualEngine(cfg)
    engine.reset()
    h = cfg.sample_time / cfg.substeps
    meter = Opacimeter(cfg, h)
    meter.reset(engine.lambda_)
    lags = []
    state = engine.state
    for _ in range(4):  # 200 sub-steps, more than the 150 of the transport delay
        lag = np.empty(cfg.substeps)
        state = integrator.rk4_sample(
            *state, 0.9, *engine.load, model_constants(engine.params), fuel_constants(cfg),
            300e3, 30e3, h, meter.lagged, meter.constants, lag,
        )
        meter.extend(lag.tolist())
        lags.extend(lag.tolist())
        assert meter.lagged == lags[-1]
    assert lags[-1] > lags[0] > 0.0  # T 0.3 -> 0.9: smoke rises
    assert meter.reading == lags[len(lags) - 1 - meter.delay_steps]
