"""``diesel-ros fit`` and ``simulate`` on CSV files: outputs, and bad input as one line."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from diesel_ros.cli import main

ROOT = Path(__file__).resolve().parents[2]
FAST = ["--na", "1", "--nb", "1", "--nk", "1", "--hidden", "3", "--max-iter", "40", "--quiet"]


def _system(u: np.ndarray, y0: float) -> np.ndarray:
    """A first-order nonlinear system, y(t) = 0.8 y(t-1) + tanh(u(t-1))."""
    y = np.empty(len(u))
    y[0] = y0
    for t in range(1, len(u)):
        y[t] = 0.8 * y[t - 1] + np.tanh(u[t - 1])
    return y


def _csv(path: Path, n: int, seed: int, header: str = '"time","u","y",notes,') -> Path:
    rng = np.random.default_rng(seed)
    u = np.repeat(rng.uniform(-2, 2, n // 5 + 1), 5)[:n]
    y = _system(u, float(seed))
    with path.open("w", newline="") as fh:
        fh.write(header + "\n")
        w = csv.writer(fh)
        for k in range(n):
            w.writerow([k * 0.5, f"{u[k]:.9g}", f"{y[k]:.9g}", *(["x"] if k % 7 == 0 else [])])
    return path


@pytest.fixture
def data(tmp_path: Path) -> list[Path]:
    return [_csv(tmp_path / f"e{i}.csv", 300, i) for i in (1, 2)]


def _one_error_line(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: "), err
    assert "Traceback" not in err[0]
    return err[0]


def test_fit_then_simulate_with_and_without_output(
    tmp_path: Path, data: list[Path], capsys: pytest.CaptureFixture[str]
) -> None:
    model = tmp_path / "model"
    assert main(["fit", *map(str, data), "--inputs", "u", "--output", "y", "--out", str(model),
                 *FAST]) == 0
    assert json.loads(capsys.readouterr().out)["kind"] == "nnoe"
    assert sorted(p.name for p in model.iterdir()) == ["model.json", "weights.safetensors"]
    test = _csv(tmp_path / "test.csv", 200, 7)
    out = tmp_path / "sim"
    assert main(["simulate", str(model), str(test), "--inputs", "u", "--output", "y",
                 "--out", str(out)]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert set(metrics) == {"rmse", "fit", "n"} and metrics["n"] == 199
    assert metrics["fit"] > 95.0
    assert (out / "prediction.png").stat().st_size > 0
    rows = list(csv.reader((out / "prediction.csv").open()))
    assert rows[0] == ["sample", "y (simulated)", "y (measured)"] and len(rows) == 201
    free = tmp_path / "free"
    assert main(["simulate", str(model), str(test), "--inputs", "u", "--out", str(free),
                 "--no-figure"]) == 0
    assert sorted(p.name for p in free.iterdir()) == ["prediction.csv"]


def test_headerless_csv_by_index_and_deep_kind(tmp_path: Path) -> None:
    pytest.importorskip("torch")
    path = _csv(tmp_path / "plain.csv", 400, 3, header="")
    path.write_text(path.read_text().lstrip("\n"))
    model = tmp_path / "deep"
    assert main(["fit", str(path), "--inputs", "1", "--output", "2", "--out", str(model),
                 "--kind", "deep", "--deep-steps", "30", "--device", "cpu", "--quiet"]) == 0
    doc = json.loads((model / "model.json").read_text())
    assert doc["kind"] == "deep" and doc["inputs"] == ["1"]
    assert main(["simulate", str(model), str(path), "--inputs", "1", "--output", "2",
                 "--out", str(tmp_path / "sim"), "--no-figure"]) == 0


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"inputs": "v"}, "e1.csv: no column 'v' (columns: 'time', 'u', 'y', 'notes')"),
        ({"bad": "3,nan,1"}, "e1.csv: row 5, column 'u': 'nan' is not finite"),
        ({"bad": "3,abc,1"}, "e1.csv: row 5, column 'u': 'abc' is not a number"),
        ({"bad": "3,1"}, "e1.csv: row 5, column 'y': missing value"),
        ({"inputs": "time"}, "input 1 is constant"),
        ({"short": 4}, "too little data"),
        ({"inputs": "y"}, "'y' is both an input and the output"),
    ],
)
def test_bad_input_is_one_line_and_writes_nothing(
    tmp_path: Path, data: list[Path], capsys: pytest.CaptureFixture[str],
    change: dict[str, object], message: str,
) -> None:
    inputs = str(change.get("inputs", "u"))
    if "bad" in change:
        lines = data[0].read_text().splitlines()
        lines[4] = str(change["bad"])
        data[0].write_text("\n".join(lines) + "\n")
    if inputs == "time":  # a constant column in place of time
        for p in data:
            p.write_text("\n".join(ln if i == 0 else "1," + ln.split(",", 1)[1]
                                   for i, ln in enumerate(p.read_text().splitlines())) + "\n")
    if "short" in change:
        for p in data:
            p.write_text("\n".join(p.read_text().splitlines()[:4]) + "\n")
    out = tmp_path / "model"
    assert main(["fit", *map(str, data), "--inputs", inputs, "--output", "y",
                 "--out", str(out), *FAST]) == 2
    assert message in _one_error_line(capsys)
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["e1.csv", "e2.csv"]


def test_simulate_refuses_other_models_and_unknown_columns(
    tmp_path: Path, data: list[Path], capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "sim"
    engine_model = ROOT / "models" / "default"
    assert main(["simulate", str(engine_model), str(data[0]), "--inputs", "u",
                 "--out", str(out)]) == 2
    assert "not a diesel_ros.generic_model file (format 'diesel_ros.model')" in (
        _one_error_line(capsys))
    model = tmp_path / "model"
    assert main(["fit", *map(str, data), "--inputs", "u", "--output", "y", "--out", str(model),
                 *FAST]) == 0
    capsys.readouterr()
    assert main(["simulate", str(model), str(data[0]), "--inputs", "u,y", "--out",
                 str(out)]) == 2
    assert "the model has 1 input(s) (u), --inputs gives 2" in _one_error_line(capsys)
    assert main(["simulate", str(model), str(data[0]), "--inputs", "w", "--out",
                 str(out)]) == 2
    assert "no column 'w'" in _one_error_line(capsys)
    assert not out.exists()


def test_fit_never_replaces_a_directory_that_is_not_a_model(
    tmp_path: Path, data: list[Path], capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "notes"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    assert main(["fit", *map(str, data), "--inputs", "u", "--output", "y", "--out", str(out),
                 *FAST]) == 2
    assert "exists and is not a model directory" in _one_error_line(capsys)
    assert sorted(p.name for p in out.iterdir()) == ["keep.txt"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["e1.csv", "e2.csv", "notes"]
    model = tmp_path / "model"
    for _ in range(2):  # a model directory is replaced whole
        assert main(["fit", *map(str, data), "--inputs", "u", "--output", "y",
                     "--out", str(model), *FAST]) == 0
    assert sorted(p.name for p in model.iterdir()) == ["model.json", "weights.safetensors"]


def test_fit_with_prune_writes_the_removed_weights(
    tmp_path: Path, data: list[Path], capsys: pytest.CaptureFixture[str]
) -> None:
    model = tmp_path / "model"
    assert main(["fit", *map(str, data), "--inputs", "u", "--output", "y", "--out", str(model),
                 *FAST, "--prune"]) == 0
    doc = json.loads((model / "model.json").read_text())
    pruning = doc["report"]["pruning"]
    assert pruning["applied"] == bool(pruning.get("remove")), pruning
    assert len(doc["structure"].get("pruned", [])) == (pruning.get("remove") or 0)
    assert main(["fit", *map(str, data), "--inputs", "u", "--output", "y", "--out", str(model),
                 *FAST, "--no-prune"]) == 0
    doc = json.loads((model / "model.json").read_text())
    assert doc["report"]["pruning"]["reason"] == "not asked" and "pruned" not in doc["structure"]
