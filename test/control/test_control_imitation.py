"""Imitation pre-training of NN_U (diesel_ros.control.imitation)."""

import numpy as np
import pytest
from control_fakes import LinearDirectModel, LinearPlant

from diesel_ros.control.controller import ControllerConfig, NeuralController, ReferenceWindow
from diesel_ros.control.errors import ControlConfigError, ControlInputError
from diesel_ros.control.imitation import Demonstrations, demonstrate, fit_network
from diesel_ros.control.network import NetworkConfig
from diesel_ros.signals.reference import ReferenceProfile

PROFILE = ReferenceProfile.from_dict({
    "initial_speed": 1200, "segments": [
        {"hold": 2}, {"step": 1400, "hold": 3}, {"ramp": 1600, "duration": 2, "hold": 3},
        {"step": 1300, "hold": 3}]})


class _Expert:
    """A proportional governor: T = 0.3 + 2e-3 (R_ref(k+1) - R(k))."""

    def reset(self):
        pass

    def control(self, k, output, profile):
        return 0.3 + 2e-3 * (profile.speed(k + 1) - output.speed)


def _extended(seed=0):
    return NeuralController(LinearDirectModel(), ControllerConfig(
        network=NetworkConfig(inputs="extended", seed=seed)))


def test_shadow_step_records_the_applied_command():
    ctrl = _extended()
    refs = ReferenceWindow(1250.0, 1260.0, 1.0, 1.0)
    x0 = ctrl.shadow_step(1200.0, 0.1, 2.0, refs, 150.0, 0.42)
    x1 = ctrl.shadow_step(1210.0, 0.11, 2.1, refs, 151.0, 0.5)
    assert x0.shape == (8,) and x1[7] == 0.42  # T(k-1) is the applied command
    assert x1[5] == 0.11 and x1[6] == 151.0 and x1[1] == 1210.0 and x1[2] == 1200.0
    assert ctrl.history.value("pump_position", 1) == 0.5
    with pytest.raises(ControlInputError):
        ctrl.shadow_step(1210.0, 0.11, 2.1, refs, 151.0, 1.5)


def test_fit_reproduces_the_expert_it_watched():
    plant = LinearPlant()
    demos = demonstrate(plant, _Expert(), _extended(), PROFILE)
    assert demos.inputs.shape == (PROFILE.n_samples, 8)
    student = _extended(seed=3)
    before = np.sqrt(np.mean((np.array([student.net.output(x) for x in demos.inputs])
                              - demos.commands) ** 2))
    rms = fit_network(student, demos)
    assert rms < 0.1 * before and rms < 0.01
    # and it governs the plant as the expert does
    from diesel_ros.control.runner import run_closed_loop
    student.learning = False
    run = run_closed_loop(plant, student, PROFILE)
    np.testing.assert_allclose(run["pump_position"], demos.commands, atol=0.03)


def test_fit_checks_the_input_count():
    demos = Demonstrations(np.zeros((4, 5)), np.zeros(4))
    with pytest.raises(ControlConfigError, match="inputs"):
        fit_network(_extended(), demos)


def test_random_profiles_are_seeded_and_inside_the_speed_range():
    from diesel_ros.control.imitation import random_profiles

    a, b = random_profiles(3, seed=1), random_profiles(3, seed=1)
    other = random_profiles(3, seed=2)
    for p, q in zip(a, b, strict=True):
        np.testing.assert_array_equal(p.speed_array(p.n_samples), q.speed_array(q.n_samples))
    assert not np.array_equal(a[0].speed_array(50), other[0].speed_array(50))
    for p in a:
        speeds = p.speed_array(p.n_samples)
        assert speeds.min() >= 1000.0 and speeds.max() <= 2300.0 and p.n_samples > 100
