import json

import numpy as np
import pytest
from control_fakes import paper_like_model

from diesel_ros.control import load_controller, save_controller
from diesel_ros.control.controller import ControllerConfig, NeuralController, ReferenceWindow
from diesel_ros.control.direct_model import NeuralDirectModel
from diesel_ros.control.errors import (
    ControlError,
    ControllerFileNotFoundError,
    CorruptControllerFileError,
)
from diesel_ros.control.learning import LearningConfig
from diesel_ros.control.network import NetworkConfig
from diesel_ros.fileformat import FileFormatError


@pytest.fixture
def trained(tmp_path):
    model = NeuralDirectModel(paper_like_model())
    ctrl = NeuralController(model, ControllerConfig(
        eta_op=0.2, learning=LearningConfig(step_max=2.0), opacity_penalty="excess"))
    for i in range(6):
        ctrl.step(1200.0 + i, 0.1, 3.0, ReferenceWindow(1300.0, 1300.0, 1.0, 1.0))
    ctrl.eta_op = 0.4
    save_controller(ctrl, tmp_path / "ctrl")
    return ctrl, model, tmp_path / "ctrl"


def test_round_trip(trained):
    ctrl, model, path = trained
    back = load_controller(path, model)
    np.testing.assert_array_equal(back.weights, ctrl.weights)
    np.testing.assert_array_equal(back.P, ctrl.P)
    assert back.eta_op == 0.4 and back.config.learning.step_max == 2.0
    assert back.config.learning.trace_max == float("inf")
    assert back.config.opacity_penalty == "excess"
    assert back.config == ctrl.snapshot_config()
    meta = json.loads((path / "controller.json").read_text())  # strict JSON (no Infinity)
    assert "Infinity" not in (path / "controller.json").read_text()
    assert meta["format"] == "diesel_ros.controller" and meta["format_version"] == 1
    # the same commands from here on, learning included
    refs = ReferenceWindow(1300.0, 1310.0, 1.0, 1.0)
    for c in (ctrl, back):
        c.reset()
    for i in range(5):
        a, b = ctrl.step(1250.0 + i, 0.1, 2.0, refs), back.step(1250.0 + i, 0.1, 2.0, refs)
        assert a == b


def test_files_from_before_the_opacity_smoothing_keep_eq23s_input(trained, tmp_path):
    """A controller trained before ``network.opacity_smoothing`` existed read Op_hat itself;
    it must load with 0, not with whatever the default is now."""
    _, model, path = trained
    cfg = path / "controller.json"
    meta = json.loads(cfg.read_text())
    del meta["network"]["opacity_smoothing"]
    cfg.write_text(json.dumps(meta))
    assert load_controller(path, model).config.network.opacity_smoothing == 0.0
    smoothed = NeuralController(model, ControllerConfig(
        network=NetworkConfig(opacity_smoothing=0.65)))
    back = load_controller(save_controller(smoothed, tmp_path / "smoothed"), model)
    assert back.config.network.opacity_smoothing == 0.65


def test_files_written_before_the_shared_format_still_load(trained):
    ctrl, model, path = trained
    cfg = path / "controller.json"
    meta = json.loads(cfg.read_text())
    del meta["format_version"]
    meta.update(format="diesel_ros.control.NeuralController", version=1)
    cfg.write_text(json.dumps(meta))
    np.testing.assert_array_equal(load_controller(path, model).P, ctrl.P)
    meta["version"] = 2
    cfg.write_text(json.dumps(meta))
    with pytest.raises(CorruptControllerFileError, match="version 2"):
        load_controller(path, model)


def test_missing_files(trained, tmp_path):
    _, model, path = trained
    with pytest.raises(ControllerFileNotFoundError):
        load_controller(tmp_path / "nowhere", model)
    (path / "weights.safetensors").unlink()
    with pytest.raises(ControllerFileNotFoundError, match="weights"):
        load_controller(path, model)
    (path / "controller.json").unlink()
    with pytest.raises(ControllerFileNotFoundError, match=r"controller\.json") as info:
        load_controller(path, model)
    assert isinstance(info.value, FileNotFoundError | FileFormatError)


def _edit_meta(path, change):
    cfg = path / "controller.json"
    meta = json.loads(cfg.read_text())
    change(meta)
    cfg.write_text(json.dumps(meta))


def _edit_tensors(path, change):
    from safetensors.numpy import load_file, save_file

    arrays = load_file(str(path / "weights.safetensors"))
    change(arrays)
    save_file(arrays, str(path / "weights.safetensors"))


DAMAGE = {
    "json": lambda p: (p / "controller.json").write_text("{not json"),
    "format": lambda p: _edit_meta(p, lambda m: m.update(format="pickle")),
    "field": lambda p: _edit_meta(p, lambda m: m["network"].update(hidden=-3)),
    "unknown field": lambda p: _edit_meta(p, lambda m: m["learning"].update(bogus=1)),
    "tensors": lambda p: (p / "weights.safetensors").write_bytes(b"\x00garbage" * 10),
    "shape": lambda p: _edit_meta(p, lambda m: m["network"].update(hidden=4)),
    "delay": lambda p: _edit_meta(p, lambda m: m.update(delay=7)),
    "missing": lambda p: _edit_meta(p, lambda m: m.pop("pump_max")),
    "type": lambda p: _edit_meta(p, lambda m: m.update(pump_min="low")),
    "extra": lambda p: _edit_tensors(p, lambda a: a.update(bias=np.zeros(2))),
    "nan": lambda p: _edit_tensors(p, lambda a: a["P"].__setitem__((0, 0), np.nan)),
}


@pytest.mark.parametrize("damage", sorted(DAMAGE))
def test_corrupt_files(trained, damage):
    _, model, path = trained
    DAMAGE[damage](path)
    with pytest.raises(CorruptControllerFileError) as info:
        load_controller(path, model)
    assert isinstance(info.value, ControlError) and isinstance(info.value, FileFormatError)
    assert str(path) in str(info.value)  # the message names the file


def test_files_holding_only_p_load_by_factoring_it(trained):
    """Controllers saved before the square-root form hold w and P, no S."""
    from safetensors.numpy import load_file, save_file

    ctrl, model, path = trained
    meta = json.loads((path / "controller.json").read_text())
    del meta["p_factor"]
    (path / "controller.json").write_text(json.dumps(meta))
    tensors = load_file(str(path / "weights.safetensors"))
    del tensors["S"]
    save_file(tensors, str(path / "weights.safetensors"))
    back = load_controller(path, model)
    np.testing.assert_allclose(back.P, ctrl.P, rtol=1e-12, atol=1e-14)
    np.testing.assert_array_equal(back.weights, ctrl.weights)
