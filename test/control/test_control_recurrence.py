"""The recurrent gradient of eq. (21) (control/recurrence.py, ``learning.recurrent_cap``)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from control_fakes import FakeModel, FakeNet, FakeSub

from diesel_ros.control import (
    ControlConfigError,
    ControllerConfig,
    LearningConfig,
    NeuralController,
    ReferenceWindow,
    kernels,
    load_controller,
    save_controller,
)
from diesel_ros.control.direct_model import NeuralDirectModel
from diesel_ros.control.network import NetworkConfig

REFS = ReferenceWindow(speed=1250.0, speed_next=1260.0, opacity=1.0, opacity_next=1.0)
ROUTES = ["numpy", "fused", "unpacked"] if kernels.COMPILED else ["numpy"]


def _memoryless_opacity_model(delay: int = 4) -> FakeModel:
    """Op(k) from T(k-d), R(k-d), airflow(k-d) only (no Op(k-1) term), so Op_hat(k+d-1)
    depends on the commands through T(k-1) alone: the one path the recurrence follows,
    which makes it exact here."""
    speed = FakeSub("speed", ["pump_position"],
                    FakeNet(2, [1], [1], np.array([1.2, -0.35, 300.0]), bias=30.0))
    opacity = FakeSub("opacity", ["pump_position", "speed", "airflow"],
                      FakeNet(1, [1, 1, 1], [delay] * 3, np.array([0.0, 40.0, 0.002, -30.0]),
                              bias=-5.0))
    return FakeModel(delay, {"speed": speed, "opacity": opacity})


def _controller(route: str, cap: float, *, law: str = "robust", weights=None,
                smoothing: float = 0.65) -> NeuralController:
    cfg = ControllerConfig(
        network=NetworkConfig(init_command=0.3, opacity_smoothing=smoothing),
        learning=LearningConfig(law=law, recurrent_cap=cap), eta_op=0.5)
    ctrl = NeuralController(NeuralDirectModel(_memoryless_opacity_model()), cfg,
                            weights=weights)
    ctrl.compiled = route != "numpy"
    if route == "unpacked":
        ctrl._pack = None  # the compiled step with the direct model left in Python
    return ctrl


def _measurements(n: int = 40, seed: int = 3) -> list[tuple[float, float, float]]:
    rng = np.random.default_rng(seed)
    return [(1200 + 30 * rng.normal(), 0.1 + 0.005 * rng.normal(), 2 + rng.random())
            for _ in range(n)]


def _commands(ctrl: NeuralController, samples) -> tuple[np.ndarray, list[np.ndarray]]:
    """T(k) and the kept gradient G(k) along ``samples``, learning off (W fixed)."""
    ctrl.learning = False
    commands, grads = [], []
    for speed, airflow, opacity in samples:
        command, diag = ctrl.step(speed, airflow, opacity, REFS)
        assert not diag.saturated  # inside the pump range: T = U, differentiable
        commands.append(command)
        grads.append(ctrl._grad_prev.copy())
    return np.array(commands), grads


@pytest.mark.parametrize("route", ROUTES)
def test_kept_gradient_is_the_total_derivative_of_the_commands(route):
    """With W fixed and the measurements given, T(k) depends on W directly and through
    the opacity input x(k) <- Op_hat(k+d-1) <- T(k-1): G(k) must be dT(k)/dW along both,
    checked against central differences of the whole command sequence."""
    samples = _measurements()
    ctrl = _controller(route, cap=1e9)
    w0 = ctrl.net.w.copy()
    _, grads = _commands(ctrl, samples)
    rng = np.random.default_rng(0)
    eps = 1e-6
    grown = 0
    for _ in range(3):
        v = rng.normal(size=w0.shape)
        v /= np.linalg.norm(v)
        t_plus, _ = _commands(_controller(route, 1e9, weights=w0 + eps * v), samples)
        t_minus, _ = _commands(_controller(route, 1e9, weights=w0 - eps * v), samples)
        fd = (t_plus - t_minus) / (2 * eps)
        along = np.array([g @ v for g in grads])
        np.testing.assert_allclose(along, fd, rtol=1e-5, atol=1e-8)
        # the direct path alone would not do: the loop through the opacity matters here
        plain = _controller(route, 0.0, weights=w0)
        _, plain_grads = _commands(plain, samples)
        grown += np.abs(np.array([g @ v for g in plain_grads]) - fd).max() > 1e-4
    assert grown == 3


@pytest.mark.parametrize("route", ROUTES)
def test_cap_bounds_the_kept_gradient_and_zero_or_the_paper_law_keeps_du_dw(route):
    samples = _measurements()
    capped = _controller(route, cap=1.0)
    w0 = capped.net.w.copy()
    _, grads = _commands(capped, samples)
    for law, cap in (("robust", 0.0), ("paper", 3.0)):  # both: dU/dW, eq. (19)'s
        off = _controller(route, cap, law=law, weights=w0)
        off.learning = False
        plain = []
        for speed, airflow, opacity in samples:
            k = off.step(speed, airflow, opacity, REFS)[1].k
            x = (REFS.speed_next, speed, off.history.value("speed", k - 1),
                 REFS.opacity_next, float(off._raw[4]))  # eq. (23)'s inputs, as read
            _, du_dw = off.net.output_and_gradient(x)
            np.testing.assert_allclose(off._grad_prev, du_dw, rtol=1e-12, atol=1e-14)
            plain.append(du_dw)
    for g, p in zip(grads, plain, strict=True):
        assert np.linalg.norm(g) <= np.linalg.norm(p) * (1 + 1e-12)
    _, free = _commands(_controller(route, cap=1e9, weights=w0), samples)
    assert max(np.linalg.norm(g) / np.linalg.norm(p)
               for g, p in zip(free, plain, strict=True)) > 1.0  # so the cap did bind


def test_routes_learn_the_same_with_the_recurrence():
    """Learning on, the three routes give the same commands and weights (to round-off)."""
    if not kernels.COMPILED:
        pytest.skip("kernels run compiled only")
    runs = []
    for route in ROUTES:
        ctrl = _controller(route, cap=3.0)
        commands = [ctrl.step(*m, REFS)[0] for m in _measurements(200, seed=5)]
        runs.append((np.array(commands), ctrl.weights))
    for commands, weights in runs[1:]:
        assert np.abs(commands - runs[0][0]).max() <= 1e-10
        assert np.abs(weights - runs[0][1]).max() <= 1e-9
    assert np.ptp(runs[0][0]) > 0.05


@pytest.mark.parametrize("bad", [-1.0, float("nan"), float("inf")])
def test_bad_recurrent_caps_are_refused(bad):
    with pytest.raises(ControlConfigError, match="recurrent_cap"):
        LearningConfig(recurrent_cap=bad)


def test_files_from_before_the_recurrence_keep_du_dw(tmp_path):
    """A controller trained before ``learning.recurrent_cap`` learned along dU/dW; it loads
    with 0, not with today's default."""
    ctrl = _controller("numpy", cap=3.0)
    path = save_controller(ctrl, tmp_path / "c")
    model = ctrl.model
    assert load_controller(path, model).config.learning.recurrent_cap == 3.0
    meta = json.loads((path / "controller.json").read_text())
    del meta["learning"]["recurrent_cap"]
    (path / "controller.json").write_text(json.dumps(meta))
    assert load_controller(path, model).config.learning.recurrent_cap == 0.0
