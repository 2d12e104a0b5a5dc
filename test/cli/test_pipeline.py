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


def test_identify_report(model_dir: Path) -> None:
    report = json.loads((model_dir / "report.json").read_text())
    assert set(report["structure"]) >= {"speed", "intake_pressure", "opacity"}
    for part in ("train", "validation"):
        fit = report["fit"][part]
        assert fit["speed"] > 90 and fit["intake_pressure"] > 85 and fit["opacity"] > 60
    assert report["fpe"]


def test_identify_bad_bag(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "empty").mkdir()
    code = main(["identify", str(tmp_path / "empty"), "--validation", str(tmp_path / "empty"),
                 "--out", str(tmp_path / "m")])
    assert code == 2
    assert "error:" in capsys.readouterr().err


def test_sweep_reproduces_the_papers_trend(model_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "sweep"
    assert main(["sweep", "--model", str(model_dir), "--out", str(out), "--plants", "physics",
                 "--eta-op", "0", "0.8", "--max-passes", "4"]) == 0
    runs = json.loads((out / "metrics.json").read_text())["runs"]
    by = {(r["controller"], r["eta_op"]): r for r in runs}
    keys = {"controller", "eta_op", "speed_rmse", "speed_rmse_transient", "opacity_peak",
            "opacity_excess", "plant"}
    assert all(keys <= set(r) for r in runs)
    low, high = by[("neural", 0.0)], by[("neural", 0.8)]
    assert high["opacity_peak"] < low["opacity_peak"]
    assert high["speed_rmse_transient"] > low["speed_rmse_transient"]
    assert ("baseline", None) in by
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
    assert single == pytest.approx(multi, rel=1e-12)


def test_neural_plant_loop(model_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["loop", "--model", str(model_dir), "--plant", "neural",
                 "--controller", "baseline"]) == 0
    out = capsys.readouterr().out
    result = json.loads(out[out.index("{"):])
    assert np.isfinite(result["speed_rmse"]) and result["speed_rmse"] < 200
