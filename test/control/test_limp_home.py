"""The limp-home governor: bounded, under the smoke limit, holding the speed it took over at."""

import math

import pytest

from diesel_ros.control.baseline import SmokeLimiterMap
from diesel_ros.control.errors import ControlConfigError, ControlInputError
from diesel_ros.control.limp_home import LimpHome, LimpHomeConfig
from diesel_ros.engine import EngineConfig, VirtualEngine


def _settle(engine: VirtualEngine, pump: float, n: int = 150):
    out = engine.reset()
    for _ in range(n):
        out = engine.step(pump)
    return out


def test_holds_the_speed_it_took_over_at_on_the_engine():
    engine = VirtualEngine(EngineConfig(sample_time=0.1))
    out = _settle(engine, 0.45)
    law = LimpHome()
    held = law.engage(out.speed, 0.45)
    assert held == pytest.approx(out.speed)
    smoke = SmokeLimiterMap.from_engine(law.config.lambda_min)
    for _ in range(300):
        command = law.step(out.speed, out.intake_pressure)
        assert 0.0 <= command <= law.config.pump_max
        assert command <= smoke(out.speed, out.intake_pressure) + 1e-9
        out = engine.step(command)
    assert abs(out.speed - held) < 20.0


def test_hold_speed_is_clipped_and_takeover_is_bumpless():
    law = LimpHome(LimpHomeConfig(), smoke_map=SmokeLimiterMap.from_function(lambda r, p: 1.0))
    assert law.engage(3000.0, 0.9) == law.config.hold_max_rpm
    assert law.engage(300.0, 0.05) == law.config.hold_min_rpm
    law.engage(1500.0, 0.42)
    assert law.step(1500.0, 150.0) == pytest.approx(0.42)  # no error: the last command
    law.engage(1500.0, 0.99)  # start inside the limp ceiling
    assert law.step(1500.0, 150.0) == pytest.approx(law.config.pump_max)


def test_never_fails_on_bad_measurements_and_refuses_bad_setup():
    law = LimpHome()
    with pytest.raises(ControlInputError):
        law.step(1000.0, 120.0)  # not engaged
    with pytest.raises(ControlInputError):
        law.engage(math.nan, 0.3)
    law.engage(1200.0, 0.3)
    assert law.step(math.nan, 120.0) == pytest.approx(0.3)
    law.release()
    assert not law.engaged
    for bad in ({"hold_min_rpm": 2000.0, "hold_max_rpm": 1000.0}, {"pump_max": 1.5},
                {"kp": -1.0}, {"ti": math.inf}):
        with pytest.raises(ControlConfigError):
            LimpHomeConfig(**bad)
