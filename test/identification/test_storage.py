"""Model files: round trip, and every kind of missing or corrupt file."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from ident_synthetic import engine_record, known_engine_model

from diesel_ros.identification import ModelFileError, load_model, save_model


@pytest.fixture
def saved(tmp_path: Path) -> tuple[Path, object]:
    model = known_engine_model()
    save_model(model, tmp_path / "model")
    return tmp_path / "model", model


def _simulate(model, record):
    return model.simulate(record["pump_position"], {n: record[n][:3] for n in model.submodels})


def test_round_trip_gives_identical_simulations(saved):
    path, model = saved
    loaded = load_model(path)
    rec = engine_record(model, 300, seed=5)
    a, b = _simulate(model, rec), _simulate(loaded, rec)
    for name in a:
        np.testing.assert_array_equal(a[name], b[name])
    assert loaded.delay == model.delay == 3
    assert loaded.sample_time == 0.1 and loaded.u_f_max_mg == 150.0
    assert loaded.signal_ranges == model.signal_ranges
    doc = json.loads((path / "model.json").read_text())
    assert doc["submodels"]["speed"]["regressors"] == [
        "speed(k-1)",
        "speed(k-2)",
        "pump_position(k-1)",
    ]


def _edit_json(path: Path, change) -> None:
    doc = json.loads((path / "model.json").read_text())
    change(doc)
    (path / "model.json").write_text(json.dumps(doc))


@pytest.mark.parametrize(
    "change, match",
    [
        (lambda d: d.pop("submodels"), "missing key 'submodels'"),
        (lambda d: d.update(format_version=99), "format version 99"),
        (lambda d: d.update(format="something else"), "not a diesel_ros.model file"),
        (lambda d: d.update(format_version=True), "format version True"),
        (lambda d: d.update(sample_time=-1), "sample_time"),
        (lambda d: d["submodels"]["speed"]["structure"].update(hidden=4), "shape"),
        (lambda d: d["submodels"]["speed"]["structure"].update(na="two"), "wrong type"),
        (lambda d: d["submodels"]["speed"]["scaling"].update(y_std=0.0), "positive"),
        (lambda d: d["submodels"]["speed"]["scaling"].update(u_mean=[1, 2]), "u_mean"),
        (lambda d: d["submodels"]["speed"].update(inputs=["speed", "x"]), "unknown signal"),
        (lambda d: d["submodels"]["speed"].update(inputs=["speed", "airflow"]), "input names"),
        (lambda d: d["submodels"]["opacity"].pop("scaling"), "missing key 'scaling'"),
    ],
)
def test_bad_model_json_is_refused_with_the_file_named(saved, change, match):
    path, _ = saved
    _edit_json(path, change)
    with pytest.raises(ModelFileError, match=match) as info:
        load_model(path)
    assert "model.json" in str(info.value)


def test_missing_files_are_named(saved, tmp_path):
    path, _ = saved
    with pytest.raises(ModelFileError, match="not found"):
        load_model(tmp_path / "nowhere")
    (path / "weights.safetensors").unlink()
    with pytest.raises(ModelFileError, match=r"weights\.safetensors"):
        load_model(path)
    (path / "model.json").unlink()
    with pytest.raises(ModelFileError, match=r"model\.json"):
        load_model(path)


def test_invalid_json_is_refused(saved):
    path, _ = saved
    (path / "model.json").write_text("{not json")
    with pytest.raises(ModelFileError, match="not valid JSON"):
        load_model(path)


def test_corrupt_or_nan_weights_are_refused(saved):
    from safetensors.numpy import load_file, save_file

    path, _ = saved
    weights = path / "weights.safetensors"
    tensors = load_file(str(weights))
    tensors["speed.W1"][0, 0] = np.nan
    save_file(tensors, str(weights))
    with pytest.raises(ModelFileError, match="NaN"):
        load_model(path)
    del tensors["speed.W1"]
    save_file(tensors, str(weights))
    with pytest.raises(ModelFileError, match=r"missing tensor\(s\) 'speed\.W1'"):
        load_model(path)
    tensors["speed.W1"] = np.zeros((3, 5))
    save_file(tensors, str(weights))
    with pytest.raises(ModelFileError, match=r"'speed\.W1' has shape \(3, 5\).*needs \(3, 4\)"):
        load_model(path)
    tensors["speed.W1"] = np.zeros((3, 4))
    tensors["speed.bias"] = np.zeros(3)
    save_file(tensors, str(weights))
    with pytest.raises(ModelFileError, match=r"unexpected tensor\(s\) 'speed\.bias'"):
        load_model(path)
    weights.write_bytes(b"\x00garbage" * 10)
    with pytest.raises(ModelFileError, match="not a valid safetensors"):
        load_model(path)


def test_files_written_before_the_shared_format_still_load(saved):
    """Version 1 files of the old writer: format name of its own, a weights_file key."""
    path, model = saved
    doc = json.loads((path / "model.json").read_text())
    assert doc["format"] == "diesel_ros.model" and doc["format_version"] == 1
    _edit_json(path, lambda d: d.update(format="diesel_ros.identification.model",
                                        weights_file="weights.safetensors"))
    loaded = load_model(path)
    rec = engine_record(model, 100, seed=5)
    a, b = _simulate(model, rec), _simulate(loaded, rec)
    for name in a:
        np.testing.assert_array_equal(a[name], b[name])


def test_a_model_file_error_is_a_file_format_error(tmp_path):
    from diesel_ros.fileformat import FileFormatError
    from diesel_ros.identification import IdentificationError

    with pytest.raises(FileFormatError) as info:
        load_model(tmp_path / "nowhere")
    assert isinstance(info.value, IdentificationError)
