"""``diesel-ros pretrain``: a controller directory the controller node loads."""

from pathlib import Path

import numpy as np

from diesel_ros.cli import main

ROOT = Path(__file__).resolve().parents[2]
MODEL = ROOT / "models" / "default"
SHORT = "initial_speed: 1200\nsegments:\n  - {hold: 0.5}\n  - {step: 1500, hold: 2.0}\n"


def test_pretrain_writes_a_loadable_controller(tmp_path, capsys):
    from diesel_ros.control import load_controller
    from diesel_ros.control.direct_model import NeuralDirectModel
    from diesel_ros.identification import load_model

    profile = tmp_path / "short.yaml"
    profile.write_text(SHORT)
    out = tmp_path / "ctrl"
    argv = ["pretrain", "--model", str(MODEL), "--eta-op", "1", "--out", str(out),
            "--profile", str(profile), "--random-profiles", "0", "--rounds", "1",
            "--cache", str(tmp_path / "cache")]
    assert main(argv) == 0
    assert "fit RMS" in capsys.readouterr().out
    ctrl = load_controller(out, NeuralDirectModel(load_model(MODEL)))
    assert ctrl.config.network.inputs == "extended" and ctrl.eta_op == 1.0
    # a second call reads the cache and writes the same weights
    assert main([*argv[:6], str(tmp_path / "again"), *argv[7:]]) == 0
    again = load_controller(tmp_path / "again", NeuralDirectModel(load_model(MODEL)))
    np.testing.assert_array_equal(again.weights, ctrl.weights)
    # the rule of every command: an existing --out is refused, a bad eta a one-line error
    assert main(argv) != 0
    assert main([*argv[:4], "-1", argv[5], str(tmp_path / "x"), *argv[7:]]) != 0
    assert "--eta-op" in capsys.readouterr().err
