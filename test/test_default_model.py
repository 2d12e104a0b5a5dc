"""The model shipped in the package: it loads, and it is what the sample bags give.

``make model`` identifies it from bags/identification and bags/validation; this test
re-simulates it on the validation bag and checks that the figures in its report are the
ones the bag gives now (a model regenerated from other data, or a report edited by hand,
fails), and that the installed copy is the repository's.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from diesel_ros.bag import read_signals
from diesel_ros.identification import fit_percent, load_model

REPO = Path(__file__).resolve().parents[1]
MODEL = REPO / "models" / "default"
SIGNALS = ("speed", "intake_pressure", "airflow", "opacity")


@pytest.fixture(scope="module")
def report() -> dict:
    return json.loads((MODEL / "report.json").read_text())


def test_it_loads_with_the_paper_structure(report: dict) -> None:
    model = load_model(MODEL)
    assert sorted(model.submodels) == sorted(SIGNALS)
    assert model.delay == report["delay"]["d"] == 4
    assert model.sample_time == pytest.approx(0.1)


@pytest.mark.parametrize("bag, split", [("validation", "validation"),
                                        ("identification", "train")])
def test_its_report_is_what_the_bags_give(report: dict, bag: str, split: str) -> None:
    model = load_model(MODEL)
    record = read_signals(REPO / "bags" / bag).signals
    n0 = model.max_lag
    sim = model.simulate(record["pump_position"], {s: record[s][:n0] for s in model.submodels})
    for signal in SIGNALS:
        fit = fit_percent(record[signal][n0:], sim[signal][n0:])
        assert fit == pytest.approx(report["fit"][split][signal], abs=1e-9), signal
    assert report["data"][f"{split}_samples"] == len(record["speed"])
    # the figures the README reports for it
    assert report["fit"]["validation"]["speed"] > 98.5
    assert report["fit"]["validation"]["opacity"] > 90.0


def test_the_installed_copy_is_the_repositorys() -> None:
    from diesel_ros.system.share import default_model

    installed = default_model()
    for name in ("model.json", "report.json", "weights.safetensors"):
        assert (installed / name).read_bytes() == (MODEL / name).read_bytes(), name
    assert np.array_equal(load_model(installed).simulate(np.full(50, 0.4), {
        s: np.zeros(10) for s in SIGNALS})["speed"], load_model(MODEL).simulate(
        np.full(50, 0.4), {s: np.zeros(10) for s in SIGNALS})["speed"])
