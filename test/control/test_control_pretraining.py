"""Pre-training NN_U by DAgger on the NMPC (diesel_ros.control.pretraining)."""

from pathlib import Path

import numpy as np
import pytest
from control_fakes import LinearDirectModel, LinearPlant

from diesel_ros.control import pretraining
from diesel_ros.control.controller import ControllerConfig, NeuralController
from diesel_ros.control.errors import ControlConfigError
from diesel_ros.control.network import NetworkConfig
from diesel_ros.control.pretraining import PretrainConfig, apply, dagger_round, pretrained
from diesel_ros.signals.reference import ReferenceProfile

MODEL = Path(__file__).resolve().parents[2] / "models" / "default"
SHORT = ReferenceProfile.from_dict({
    "initial_speed": 1200, "segments": [{"hold": 0.5}, {"step": 1500, "hold": 2.0}],
    "opacity": {"limit": 1.0}})


class _Expert:
    """A proportional governor that records what it was told the plant got."""

    def __init__(self):
        self.applied_commands: list[float] = []

    def reset(self):
        self.applied_commands.clear()

    def control(self, k, output, profile):
        return 0.3 + 2e-3 * (profile.speed(k + 1) - output.speed)

    def applied(self, command):
        self.applied_commands.append(command)


def _extended(seed=0):
    return NeuralController(LinearDirectModel(), ControllerConfig(
        network=NetworkConfig(inputs="extended", seed=seed)))


def test_dagger_round_labels_the_students_own_states():
    plant, expert, student = LinearPlant(), _Expert(), _extended(seed=1)
    demos = dagger_round(plant, expert, student, _extended(), SHORT)
    n = SHORT.n_samples
    assert demos.inputs.shape == (n, 8) and demos.commands.shape == (n,)
    # the student drove: the expert was told the student's commands, T(k-1) is the
    # student's, and the labels are the expert's answers in those states
    assert np.allclose(demos.inputs[1:, 7], expert.applied_commands[:-1])
    speeds = demos.inputs[:, 1]
    refs = np.array([SHORT.speed(k + 1) for k in range(n)])
    np.testing.assert_allclose(demos.commands, np.clip(0.3 + 2e-3 * (refs - speeds), 0, 1))
    assert student.learning  # switched back on


def test_config_is_checked():
    for bad in ({"profiles": -1}, {"rounds": 1.5}, {"max_nfev": 0}, {"ridge": -1.0},
                {"weight_per_eta": float("nan")}):
        with pytest.raises(ControlConfigError):
            PretrainConfig(**bad)


def test_paper_inputs_are_refused(tmp_path):
    with pytest.raises(ControlConfigError, match="extended"):
        pretrained(MODEL, 1.0, ControllerConfig(), SHORT, start_pump=lambda s: 0.3,
                   cache=tmp_path)


def test_pretrained_weights_are_cached_by_what_they_depend_on(tmp_path, monkeypatch):
    config = ControllerConfig(network=NetworkConfig(inputs="extended"))
    cfg = PretrainConfig(profiles=0, rounds=1, max_nfev=20, refit_nfev=10)

    def run(eta=1.0):
        return pretrained(MODEL, eta, config, SHORT, start_pump=lambda s: 0.3, cfg=cfg,
                          cache=tmp_path)

    first = run()
    # the training profile, then the student's states on it: two passes of labels
    assert first.demos.inputs.shape == (2 * SHORT.n_samples, 8)
    assert np.all((first.demos.commands >= 0) & (first.demos.commands <= 1))
    assert len(list(tmp_path.glob("imitation_*.npz"))) == 1
    # the student imitates the labels better than a fresh network
    fresh = NeuralController(LinearDirectModel(), config)
    u0 = np.array([fresh.net.output(x) for x in first.demos.inputs])
    assert first.fit_rms < np.sqrt(np.mean((u0 - first.demos.commands) ** 2))
    apply(fresh, first)
    np.testing.assert_array_equal(fresh.weights, first.weights)

    def no_nmpc(*args, **kw):
        raise AssertionError("the cache was not used")

    monkeypatch.setattr(pretraining, "_collect", no_nmpc)
    again = run()
    np.testing.assert_array_equal(again.demos.inputs, first.demos.inputs)
    np.testing.assert_array_equal(again.weights, first.weights)
    with pytest.raises(AssertionError, match="cache"):  # another eta_Op is another key
        run(3.0)
    with pytest.raises(ControlConfigError, match="weights"):
        apply(_extended_small(), first)


def _extended_small():
    return NeuralController(LinearDirectModel(), ControllerConfig(
        network=NetworkConfig(inputs="extended", hidden=3)))
