"""identify_engine end to end on records of a known interconnected model."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from ident_synthetic import engine_record, known_engine_model

from diesel_ros.identification import (
    IdentificationError,
    IdentificationOptions,
    fit_percent,
    identify_engine,
    load_model,
)

FAST = IdentificationOptions(
    speed_candidates=((1, (1,), (1,)), (2, (1,), (1,))),
    intake_pressure_candidates=((1, (1,), (1,)),),
    airflow_candidates=((0, (1, 1), (0, 0)), (1, (1, 1), (0, 0))),
    opacity_orders=(1,),
    opacity_delays=(2, 3, 4),
    hidden_for_order=3,
    hidden_candidates=(2, 3),
    max_iter=40,
    final_restarts=2,
    n_workers=1,
)


@pytest.fixture(scope="module")
def identified(tmp_path_factory) -> tuple[Path, dict, dict, list[str]]:
    truth = known_engine_model(delay=3)
    train = engine_record(truth, 1200, seed=1)
    validation = engine_record(truth, 800, seed=2)
    out = tmp_path_factory.mktemp("model")
    messages: list[str] = []
    report = identify_engine(train, validation, 0.1, out, options=FAST, progress=messages.append)
    return out, report, validation, messages


def test_report_holds_structure_fpe_fit_and_timings(identified):
    out, report, _, messages = identified
    on_disk = json.loads((out / "report.json").read_text())
    assert on_disk["fit"] == json.loads(json.dumps(report["fit"]))
    for key in ("structure", "fpe", "fit", "timings", "delay", "paper_structure", "versions"):
        assert key in on_disk
    for name in ("speed", "intake_pressure", "airflow", "opacity"):
        s = on_disk["structure"][name]
        assert s["hidden"] in (2, 3) and all("(k" in r for r in s["regressors"])
        assert {"order", "hidden", "selected"} <= on_disk["fpe"][name].keys()
        for split in ("train", "validation"):
            assert on_disk["fit"][split][name] > 90.0
    assert on_disk["delay"]["d"] == 3
    assert on_disk["structure"]["opacity"]["regressors"][1] == "pump_position(k-3)"
    assert on_disk["timings"]["total_s"] > 0
    assert on_disk["clipped_samples"]["validation"] == dict.fromkeys(on_disk["structure"], 0)
    assert any(m.startswith("speed: order") for m in messages)


def test_model_and_figures_are_written(identified):
    out, report, validation, _ = identified
    for name in ("model.json", "weights.safetensors", "report.json"):
        assert (out / name).is_file()
    for n in range(3, 9):
        assert len(list(out.glob(f"fig{n}_*.png"))) == 1
    model = load_model(out)
    n0 = model.max_lag
    sim = model.simulate(
        validation["pump_position"], {k: validation[k][:n0] for k in model.submodels}
    )
    fit = fit_percent(validation["speed"][n0:], sim["speed"][n0:])
    assert fit == pytest.approx(report["fit"]["validation"]["speed"], abs=1e-9)


def test_bad_records_are_refused(tmp_path):
    truth = known_engine_model()
    rec = engine_record(truth, 300, seed=1)
    cases = [
        ({k: v for k, v in rec.items() if k != "opacity"}, "lacks signals"),
        ({**rec, "speed": np.r_[rec["speed"][:-1], np.nan]}, "NaN"),
        ({**rec, "speed": rec["speed"][:-1]}, "samples"),
        ({k: v[:50] for k, v in rec.items()}, "at least 100"),
    ]
    for bad, match in cases:
        with pytest.raises(IdentificationError, match=match):
            identify_engine(bad, rec, 0.1, tmp_path, options=FAST)
    with pytest.raises(IdentificationError, match="sample_time"):
        identify_engine(rec, rec, 0.0, tmp_path, options=FAST)


@pytest.mark.parametrize(
    "change",
    [
        dict(n_workers=0),
        dict(max_iter=-1),
        dict(opacity_delays=()),
        dict(opacity_delays=(0,)),
        dict(final_restarts=0),
        dict(weight_decay=-1.0),
    ],
)
def test_bad_options_are_refused(change):
    with pytest.raises(IdentificationError, match="options"):
        IdentificationOptions(**change)


def test_pump_map_constant_is_estimated_from_fuel_flow():
    from diesel_ros.identification.identify import estimate_u_f_max

    rng = np.random.default_rng(0)
    T = rng.uniform(0.1, 0.9, 500)
    speed = rng.uniform(900, 2300, 500)
    fuel = np.r_[0.0, 1e-6 * 120.0 * T[:-1] * speed[1:] * np.pi / 30 * 6 / (4 * np.pi)]
    rec = {"pump_position": T, "speed": speed, "fuel_flow": fuel}
    assert estimate_u_f_max(rec) == pytest.approx(120.0)
    assert estimate_u_f_max({"pump_position": T, "speed": speed}) is None
