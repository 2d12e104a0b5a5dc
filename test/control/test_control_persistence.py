import json

import numpy as np
import pytest
from control_fakes import paper_like_model

from diesel_ros.control.controller import ControllerConfig, NeuralController, ReferenceWindow
from diesel_ros.control.direct_model import NeuralDirectModel
from diesel_ros.control.errors import (
    ControlError,
    ControllerFileNotFoundError,
    CorruptControllerFileError,
)
from diesel_ros.control.learning import LearningConfig


@pytest.fixture
def trained(tmp_path):
    model = NeuralDirectModel(paper_like_model())
    ctrl = NeuralController(model, ControllerConfig(
        eta_op=0.2, learning=LearningConfig(step_max=2.0), opacity_penalty="excess"))
    for i in range(6):
        ctrl.step(1200.0 + i, 0.1, 3.0, ReferenceWindow(1300.0, 1300.0, 1.0, 1.0))
    ctrl.eta_op = 0.4
    ctrl.save(tmp_path / "ctrl")
    return ctrl, model, tmp_path / "ctrl"


def test_round_trip(trained):
    ctrl, model, path = trained
    back = NeuralController.load(path, model)
    np.testing.assert_array_equal(back.weights, ctrl.weights)
    np.testing.assert_array_equal(back.P, ctrl.P)
    assert back.eta_op == 0.4 and back.config.learning.step_max == 2.0
    assert back.config.learning.trace_max == float("inf")
    assert back.config.opacity_penalty == "excess"
    json.loads((path / "controller.json").read_text())  # strict JSON (no Infinity)
    assert "Infinity" not in (path / "controller.json").read_text()


def test_missing_files(trained, tmp_path):
    _, model, path = trained
    with pytest.raises(ControllerFileNotFoundError):
        NeuralController.load(tmp_path / "nowhere", model)
    (path / "weights.safetensors").unlink()
    with pytest.raises(ControllerFileNotFoundError, match="weights"):
        NeuralController.load(path, model)


@pytest.mark.parametrize("damage", ["json", "format", "field", "tensors", "shape", "delay"])
def test_corrupt_files(trained, damage):
    _, model, path = trained
    cfg = path / "controller.json"
    meta = json.loads(cfg.read_text())
    if damage == "json":
        cfg.write_text("{not json")
    elif damage == "format":
        cfg.write_text(json.dumps({**meta, "format": "pickle"}))
    elif damage == "field":
        meta["network"]["hidden"] = -3
        cfg.write_text(json.dumps(meta))
    elif damage == "tensors":
        (path / "weights.safetensors").write_bytes(b"\x00garbage" * 10)
    elif damage == "shape":
        meta["network"]["hidden"] = 4
        cfg.write_text(json.dumps(meta))
    elif damage == "delay":
        meta["delay"] = 7
        cfg.write_text(json.dumps(meta))
    with pytest.raises(CorruptControllerFileError) as info:
        NeuralController.load(path, model)
    assert isinstance(info.value, ControlError)
