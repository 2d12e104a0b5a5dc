import math

import numpy as np
import pytest
from control_fakes import LinearDirectModel, LinearPlant, paper_like_model

from diesel_ros.control.controller import (
    ControllerConfig,
    NeuralController,
    ReferenceWindow,
)
from diesel_ros.control.direct_model import NeuralDirectModel
from diesel_ros.control.errors import ControlConfigError, ControlInputError
from diesel_ros.control.learning import LearningConfig, initial_factor, update_eq21_covariance
from diesel_ros.control.metrics import speed_rmse
from diesel_ros.control.network import NetworkConfig
from diesel_ros.control.runner import run_closed_loop
from diesel_ros.signals.reference import ReferenceProfile

REFS = ReferenceWindow(speed=1250.0, speed_next=1260.0, opacity=1.0, opacity_next=1.0)


def _controller(eta_op=0.5, fake=None, smoothing=0.0, **kw):
    """The tests' controller; eq. (23)'s own opacity input unless ``smoothing`` is given."""
    model = NeuralDirectModel(fake or paper_like_model(delay=4, q=0.05))
    cfg = ControllerConfig(network=NetworkConfig(init_command=0.3, opacity_smoothing=smoothing),
                           eta_op=eta_op, **kw)
    return NeuralController(model, cfg), model


def _drive(ctrl, n, seed=0):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        ctrl.step(1200 + 20 * rng.normal(), 0.1 + 0.01 * rng.normal(), 2 + rng.normal(), REFS)


@pytest.mark.parametrize("a", [0.0, 0.65])
def test_update_uses_psi_equal_to_finite_differences_through_the_model(a):
    """Eq. (21)'s step equals the one built from finite-difference Psi through NN_U and the
    direct model; with ``opacity_smoothing`` a the opacity term is on x(k) =
    (1 - a) Op_hat(k+d-1) + a x(k-1), which NN_U also read at k-1."""
    fake = paper_like_model(delay=4, q=0.05)  # the nets behind the direct model
    ctrl, model = _controller(fake=fake, smoothing=a, learning=LearningConfig(law="paper"))
    _drive(ctrl, 8)
    # state before sample k: weights, P, the input x(k-1) the last command came from
    hist = ctrl.history
    w0, P0 = ctrl.net.w.copy(), ctrl.P.copy()
    k = ctrl.last_diagnostics.k + 1  # the sample about to come
    assert hist.latest("speed") == k - 1 and hist.latest("pump_position") == k - 1
    x_op_prev = float(ctrl._raw[4])  # the smoothing's state: NN_U's last opacity input
    if a == 0.0:
        assert x_op_prev == ctrl.last_diagnostics.opacity_predicted
    x_prev = (REFS.speed_next, hist.value("speed", k - 1), hist.value("speed", k - 2),
              REFS.opacity_next, x_op_prev)
    speed, airflow, opacity = 1210.0, 0.105, 2.5
    sub = fake.submodels["speed"]

    def errors(w):
        """e_y, e_z (normalised) as functions of W through U(k-1) and the direct model."""
        ctrl.net.w[:] = w
        u = ctrl.net.output(x_prev)
        phi = np.array([hist.value("speed", k - 1), hist.value("speed", k - 2), u])
        r_model = sub.net.predict_step(phi)  # R(k) as the model sees it, T(k-1) = U
        h2 = _clone_history(hist, k, speed, airflow, opacity, u)
        op_hat, _ = model.predict_opacity(h2)
        ctrl.net.w[:] = w0
        x_op = (1 - a) * op_hat + a * x_op_prev
        return (REFS.speed - r_model) / 500.0, (REFS.opacity - x_op) / 10.0

    eps = 1e-6
    psi_y, psi_z = np.empty(len(w0)), np.empty(len(w0))
    for i in range(len(w0)):
        wp, wm = w0.copy(), w0.copy()
        wp[i] += eps
        wm[i] -= eps
        (yp, zp), (ym, zm) = errors(wp), errors(wm)
        psi_y[i], psi_z[i] = (yp - ym) / (2 * eps), (zp - zm) / (2 * eps)
    h2 = _clone_history(hist, k, speed, airflow, opacity, hist.value("pump_position", k - 1))
    op_hat, _ = model.predict_opacity(h2)
    x_op = (1 - a) * op_hat + a * x_op_prev
    e_y, e_z = (REFS.speed - speed) / 500.0, (REFS.opacity - x_op) / 10.0
    expected = update_eq21_covariance(w0, P0, e_y, psi_y, e_z, psi_z, 1.0, ctrl.eta_op)
    _, diag = ctrl.step(speed, airflow, opacity, REFS)
    assert diag.updated
    np.testing.assert_allclose(ctrl.net.w, expected[0], rtol=1e-5, atol=1e-9)
    np.testing.assert_allclose(ctrl.P, expected[1], rtol=1e-5, atol=1e-9)


def _clone_history(hist, k, speed, airflow, opacity, pump_prev):
    from diesel_ros.control.history import SignalHistory

    h = SignalHistory(hist.depth)
    for t in range(k - hist.depth + 2, k + 1):
        for s, v in (("speed", speed), ("airflow", airflow), ("opacity", opacity),
                     ("pump_position", pump_prev)):
            if s == "pump_position" and t == k:
                continue
            last = s == "pump_position" and t == k - 1
            h.push(s, t, v if (t == k or last) else hist.value(s, t))
    return h


def test_non_finite_inputs_are_refused_before_any_change():
    ctrl, _ = _controller()
    _drive(ctrl, 3)
    w = ctrl.weights
    for bad in (math.nan, math.inf):
        with pytest.raises(ControlInputError, match="speed"):
            ctrl.step(bad, 0.1, 1.0, REFS)
        with pytest.raises(ControlInputError, match="reference"):
            ctrl.step(1200.0, 0.1, 1.0, ReferenceWindow(bad, 1.0, 1.0, 1.0))
    with pytest.raises(ControlInputError):
        ctrl.step(1200.0, "x", 1.0, REFS)  # type: ignore[arg-type]
    np.testing.assert_array_equal(ctrl.weights, w)
    ctrl.step(1200.0, 0.1, 1.0, REFS)  # and it goes on


def test_eta_op_is_settable_and_checked():
    ctrl, _ = _controller()
    ctrl.eta_op = 0.8
    assert ctrl.eta_op == 0.8
    for bad in (-1.0, math.nan, "0.2"):
        with pytest.raises(ControlConfigError):
            ctrl.eta_op = bad  # type: ignore[assignment]


def test_learning_off_freezes_weights_and_reset_keeps_them():
    ctrl, _ = _controller()
    _drive(ctrl, 5)
    w = ctrl.weights
    assert not np.array_equal(w, NeuralController(ctrl.model, ctrl.config).weights)
    ctrl.learning = False
    _drive(ctrl, 5)
    np.testing.assert_array_equal(ctrl.weights, w)
    ctrl.reset()
    np.testing.assert_array_equal(ctrl.weights, w)


def test_saturated_command_does_not_learn():
    ctrl, _ = _controller(pump_max=0.05)
    _drive(ctrl, 5)
    d = ctrl.last_diagnostics
    assert d.saturated and d.command == 0.05 and not d.updated
    np.testing.assert_array_equal(ctrl.factor, initial_factor(ctrl.net.n_weights))


def test_diagnostics_report_the_criterion_terms():
    ctrl, _ = _controller(eta_op=0.5)
    _drive(ctrl, 5)
    d = ctrl.last_diagnostics
    assert d.k == 4 and d.updated
    assert d.speed_error_sq >= 0 and d.opacity_error_sq_weighted >= 0
    assert d.trace_p < 10.0 * ctrl.net.n_weights
    assert d.speed_sensitivity == pytest.approx(300.0)


@pytest.mark.parametrize("law", ["paper", "robust"])
def test_learns_to_track_a_linear_plant(law):
    plant, model = LinearPlant(), LinearDirectModel()
    profile = ReferenceProfile.from_dict({
        "initial_speed": 1200, "segments": [
            {"hold": 2}, {"step": 1400, "hold": 3}, {"ramp": 1600, "duration": 2, "hold": 3},
            {"step": 1300, "hold": 3}, {"step": 1500, "hold": 3}]})
    cfg = ControllerConfig(network=NetworkConfig(init_gain=0.0, init_feedforward=0.0,
                                                 init_command=0.3),
                           learning=LearningConfig(p0=10.0, law=law))
    frozen = NeuralController(model, cfg)
    frozen.learning = False
    run = run_closed_loop(plant, frozen, profile)
    untrained = speed_rmse(run["speed"], run["speed_ref"])
    ctrl = NeuralController(model, cfg)
    errors = []
    for _ in range(4):
        run = run_closed_loop(plant, ctrl, profile)
        errors.append(speed_rmse(run["speed"], run["speed_ref"]))
    print(untrained, errors)
    assert errors[-1] < 0.2 * untrained
    assert errors[-1] < errors[0]
    # steady tracking at the end of the last pass (a 300 rpm/unit plant, no preview lag)
    assert abs(run["speed"][-1] - run["speed_ref"][-1]) < 5.0
    assert np.all(np.isfinite(ctrl.P))
