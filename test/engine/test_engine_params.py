"""EngineParams / EngineConfig: published values intact, our config validated by name."""

from __future__ import annotations

import dataclasses
import math

import pytest

from diesel_ros.engine import (
    EngineConfig,
    EngineConfigError,
    EngineError,
    EngineParams,
    PlantOutput,
)


def test_published_values_are_frozen_and_as_published() -> None:
    p = EngineParams()
    assert (p.v_d, p.n_cyl, p.r_c, p.afs) == (0.0067, 6, 17.2, 14.75)
    assert (p.j_e, p.j_tc, p.a_t, p.a_wg) == (2.5, 1.8695e-4, 7.88e-4, 3.14e-4)
    assert (p.p_amb, p.p_cb, p.p_es) == (101110.0, 99510.0, 105870.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.v_d = 1.0  # type: ignore[misc]


def test_defaults_are_the_documented_assumptions() -> None:
    cfg = EngineConfig()
    assert cfg.sample_time == 0.1
    assert cfg.integrator_step == 0.002
    assert cfg.substeps == 50
    assert (cfg.load_a, cfg.load_b, cfg.load_c) == (0.0, 0.0, 0.0175)
    assert cfg.u_f_max == 150.0
    assert all(v == 0.0 for v in cfg.noise_std.values())
    assert list(cfg.noise_std) == list(PlantOutput.__dataclass_fields__)


def test_substeps_never_exceed_the_integrator_step() -> None:
    cfg = EngineConfig(sample_time=0.05, integrator_step=0.003)
    assert cfg.substeps == 17
    assert cfg.sample_time / cfg.substeps <= 0.003


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("sample_time", 0.0),
        ("sample_time", -0.1),
        ("sample_time", math.nan),
        ("integrator_step", 0.01),
        ("integrator_step", 0.0),
        ("u_f_max", math.inf),
        ("u_f_max", "150"),
        ("initial_pump_position", 1.5),
        ("opacity_slope", 0.0),
        ("opacity_max", 120.0),
        ("noise_speed", -1.0),
        ("noise_opacity", math.nan),
        ("wastegate_band_kpa", 0.0),
        ("load_c", True),
        ("wastegate_enabled", "yes"),
        ("noise_seed", -1),
        ("noise_seed", 1.5),
        ("load_steps", "1.0, 50"),
        ("load_steps", ((1.0, 2.0, 3.0),)),
        ("load_steps", ((2.0, 10.0), (1.0, 20.0))),
        ("load_steps", ((-1.0, 10.0),)),
    ],
)
def test_bad_value_raises_naming_the_field(field: str, value: object) -> None:
    with pytest.raises(EngineConfigError, match=field):
        EngineConfig(**{field: value})


def test_inconsistent_values_name_both_fields() -> None:
    with pytest.raises(EngineConfigError, match=r"integrator_step.*sample_time"):
        EngineConfig(sample_time=0.001, integrator_step=0.002)
    with pytest.raises(EngineConfigError, match=r"high_idle_rpm.*governor_breakaway_rpm"):
        EngineConfig(high_idle_rpm=2400.0)
    with pytest.raises(EngineConfigError, match=r"governor_breakaway_rpm.*idle_speed_rpm"):
        EngineConfig(idle_speed_rpm=2000.0, governor_breakaway_rpm=1900.0)


def test_config_error_belongs_to_the_engine_area() -> None:
    assert issubclass(EngineConfigError, EngineError)
    assert issubclass(EngineConfigError, ValueError)


def test_from_mapping_converts_yaml_types() -> None:
    cfg = EngineConfig.from_mapping(
        {"sample_time": 0.05, "u_f_max": 140, "load_steps": [[10, 50], [20.5, -20]]}
    )
    assert cfg.u_f_max == 140.0 and isinstance(cfg.u_f_max, float)
    assert cfg.load_steps == ((10.0, 50.0), (20.5, -20.0))
    assert EngineConfig.from_mapping({}) == EngineConfig()


def test_from_mapping_rejects_unknown_keys_and_wrong_types() -> None:
    with pytest.raises(EngineConfigError, match=r"unknown engine config key.*sampletime"):
        EngineConfig.from_mapping({"sampletime": 0.1})
    with pytest.raises(EngineConfigError, match="opacity_lag must be a number"):
        EngineConfig.from_mapping({"opacity_lag": "0.2"})
    with pytest.raises(EngineConfigError, match="mapping"):
        EngineConfig.from_mapping([("sample_time", 0.1)])  # type: ignore[arg-type]


def test_field_names_are_the_dataclass_fields() -> None:
    names = EngineConfig.field_names()
    assert names == tuple(f.name for f in dataclasses.fields(EngineConfig))
    assert "noise_seed" in names and "load_steps" in names
