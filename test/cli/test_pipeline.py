"""End to end through the ``diesel-ros`` commands on the real nodes: record, bag info,
identify, sweep, loop (one process and one process per node), player replay.

The sweep test is the paper's result, measured: on the physics engine, raising eta_Op
lowers the opacity peak and raises the transient speed error.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from diesel_ros.bag import read_signals
from diesel_ros.cli import main

ROOT = Path(__file__).resolve().parents[2]
BAGS = ROOT / "bags"

# What the pipeline gives on the shipped bags with ``identify --quick`` (measured; the
# README's figures come from the full search, a bigger model). The code is deterministic,
# so these only move when a result does: the tolerances allow for other BLAS builds,
# not for a different structure or a different controller.
#: free-run FIT (%) of the complete model driven by T alone
QUICK_FIT = {
    "train": {"speed": 98.53, "intake_pressure": 97.37, "airflow": 96.56, "opacity": 87.34},
    "validation": {"speed": 98.56, "intake_pressure": 97.33, "airflow": 96.50,
                   "opacity": 87.56},
}
FIT_POINTS = 0.5
#: the sweep on the physics engine (``--eta-op 0 0.8 --max-passes 4 --law paper``)
SWEEP = {
    ("neural", 0.0): {"speed_rmse": 27.54, "speed_rmse_transient": 53.91,
                      "opacity_peak": 45.68, "opacity_excess": 22.48},
    ("neural", 0.8): {"speed_rmse": 71.43, "speed_rmse_transient": 137.03,
                      "opacity_peak": 1.087, "opacity_excess": 0.0087},
    # PI + smoke map on the physics engine: no model in it, the README's 51.8 / 101.4
    ("baseline", None): {"speed_rmse": 51.77, "speed_rmse_transient": 101.36,
                         "opacity_peak": 34.16, "opacity_excess": 17.26},
}
SWEEP_REL = 0.03
#: the baseline on the neural plant (``loop --plant neural --controller baseline``)
NEURAL_PLANT_BASELINE_RMSE = 51.53


@pytest.fixture(scope="module")
def model_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A model identified (quick search) from the shipped sample bags."""
    out = tmp_path_factory.mktemp("model") / "model"
    code = main(["identify", str(BAGS / "identification"), "--validation",
                 str(BAGS / "validation"), "--out", str(out), "--quick", "--no-figures"])
    assert code == 0
    return out


def test_record_and_bag_info(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = tmp_path / "run"
    assert main(["record", "--out", str(bag), "--duration", "20", "--seed", "3"]) == 0
    sig = read_signals(bag)
    assert sig.n_samples == 201 and sig.sample_time == pytest.approx(0.1)
    assert main(["bag", "info", str(bag)]) == 0
    assert "/engine/pump_position" in capsys.readouterr().out
    # the same command line again refuses to overwrite
    assert main(["record", "--out", str(bag), "--duration", "20"]) == 2


def test_record_is_deterministic(tmp_path: Path) -> None:
    for name in ("a", "b"):
        assert main(["record", "--out", str(tmp_path / name), "--duration", "10",
                     "--seed", "5", "--noise"]) == 0
    a, b = (read_signals(tmp_path / n).signals for n in ("a", "b"))
    for key in a:
        np.testing.assert_array_equal(a[key], b[key])


def test_identify_report_fit(model_dir: Path) -> None:
    report = json.loads((model_dir / "report.json").read_text())
    for part, expected in QUICK_FIT.items():
        assert report["fit"][part] == pytest.approx(expected, abs=FIT_POINTS), part


def _candidates(options: dict, name: str) -> list[tuple]:
    """The structures the options told the selection to compare for ``name``."""
    if name == "opacity":
        return [(na, (1, 1, 1), (d,) * 3) for d in options["opacity_delays"]
                for na in options["opacity_orders"]]
    return [(na, tuple(nb), tuple(nk)) for na, nb, nk in options[f"{name}_candidates"]]


def _key(row: dict) -> tuple:
    return row["na"], tuple(row["nb"]), tuple(row["nk"])


def test_identify_report_fpe_tables(model_dir: Path) -> None:
    """Figure 2 as the report tells it: every candidate scored, the minimum chosen."""
    report = json.loads((model_dir / "report.json").read_text())
    options = report["options"]
    assert set(report["fpe"]) == {"speed", "intake_pressure", "airflow", "opacity"}
    for name, table in report["fpe"].items():
        order, hidden, chosen = table["order"], table["hidden"], table["selected"]
        assert [_key(r) for r in order] == _candidates(options, name), name
        assert all(r["hidden"] == options["hidden_for_order"] for r in order)
        assert all(r["fpe"] is not None and r["fpe"] > 0 for r in order + hidden), name
        best = min(order, key=lambda r: r["fpe"])
        assert (chosen["na"], tuple(chosen["nb"]), tuple(chosen["nk"])) == _key(best), name
        assert [r["hidden"] for r in hidden] == options["hidden_candidates"]
        assert all(_key(r) == _key(best) for r in hidden)
        assert chosen["hidden"] == min(hidden, key=lambda r: r["fpe"])["hidden"], name
        structure = report["structure"][name]
        assert (structure["na"], structure["hidden"]) == (chosen["na"], chosen["hidden"])
    # the delay is the opacity candidate FPE chose: d = 4 samples on these bags
    assert report["delay"]["d"] == report["fpe"]["opacity"]["selected"]["nk"][0] == 4


def test_identify_bad_bag(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "empty").mkdir()
    code = main(["identify", str(tmp_path / "empty"), "--validation", str(tmp_path / "empty"),
                 "--out", str(tmp_path / "m")])
    assert code == 2
    assert "error:" in capsys.readouterr().err


def test_sweep_reproduces_the_papers_trend(model_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "sweep"
    # the paper's literal eq. (21) on eq. (23)'s own inputs: the figures below are its
    # result (the robust default law is measured in README.md and docs/COMPARE.md)
    assert main(["sweep", "--model", str(model_dir), "--out", str(out), "--plants", "physics",
                 "--eta-op", "0", "0.8", "--max-passes", "4", "--law", "paper",
                 "--opacity-smoothing", "0"]) == 0
    runs = json.loads((out / "metrics.json").read_text())["runs"]
    by = {(r["controller"], r["eta_op"]): r for r in runs}
    assert set(by) == set(SWEEP) and all(r["plant"] == "physics" for r in runs)
    for key, expected in SWEEP.items():
        got = {m: by[key][m] for m in expected}
        assert got == pytest.approx(expected, rel=SWEEP_REL, abs=0.01), key
    low, high = by[("neural", 0.0)], by[("neural", 0.8)]
    assert high["opacity_peak"] < low["opacity_peak"]
    assert high["speed_rmse_transient"] > low["speed_rmse_transient"]
    assert (out / "physics_speed.png").stat().st_size > 10_000
    assert (out / "physics_opacity.png").stat().st_size > 10_000


def test_loop_in_processes_matches_one_process(model_dir: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    def loop(*extra: str) -> dict | None:
        capsys.readouterr()
        code = main(["loop", "--model", str(model_dir), "--eta-op", "0.2", *extra])
        out = capsys.readouterr().out
        return json.loads(out[out.index("{"):]) if code == 0 else None

    single = loop()
    multi = loop("--processes")
    assert single is not None and multi is not None
    assert single["samples"] == multi["samples"] == 161
    assert single.pop("units") == multi.pop("units")
    assert single == pytest.approx(multi, rel=1e-12)


def test_neural_plant_loop(model_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["loop", "--model", str(model_dir), "--plant", "neural",
                 "--controller", "baseline"]) == 0
    out = capsys.readouterr().out
    result = json.loads(out[out.index("{"):])
    assert result["samples"] == 161
    assert result["speed_rmse"] == pytest.approx(NEURAL_PLANT_BASELINE_RMSE, rel=SWEEP_REL)
