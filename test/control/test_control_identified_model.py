"""The adapter on a real (tiny) identified model of the identification package."""

import numpy as np
import pytest

ident = pytest.importorskip("diesel_ros.identification")

from diesel_ros.control.controller import NeuralController, ReferenceWindow  # noqa: E402
from diesel_ros.control.direct_model import NeuralDirectModel  # noqa: E402
from diesel_ros.control.history import SignalHistory  # noqa: E402


def _tiny_model(delay=3):
    rng = np.random.default_rng(0)
    n = 120
    T = np.repeat(rng.uniform(0.1, 0.8, n // 6), 6)
    R = np.empty(n)
    R[:2] = 1200.0
    for k in range(2, n):
        R[k] = 0.6 * R[k - 1] + 0.1 * R[k - 2] + 900.0 * T[k - 1] + 100.0
    P = 100.0 + 0.05 * R
    m = 1e-4 * R + 0.001 * P
    op = np.zeros(n)
    for k in range(delay, n):
        op[k] = 0.5 * op[k - 1] + 20.0 * max(0.0, T[k - delay] - 0.5)
    specs = [
        ("speed", ["pump_position"], 2, [1], [1], np.column_stack([T]), R),
        ("intake_pressure", ["speed"], 1, [1], [1], np.column_stack([R]), P),
        ("airflow", ["speed", "intake_pressure"], 1, [1, 1], [1, 1], np.column_stack([R, P]), m),
        ("opacity", ["pump_position", "speed", "airflow"], 1, [1, 1, 1], [delay] * 3,
         np.column_stack([T, R, m]), op),
    ]
    subs = []
    for name, inputs, na, nb, nk, u, y in specs:
        net = ident.NNOE(na=na, nb=nb, nk=nk, hidden=3, seed=1).fit(u, y, max_iter=3)
        subs.append(ident.SubModel(name, tuple(inputs), net))
    return ident.DieselEngineModel(subs, sample_time=0.1)


def test_adapter_on_an_identified_model_matches_finite_differences():
    model = _tiny_model()
    direct = NeuralDirectModel(model)
    assert direct.delay == model.delay == 3

    def history(shift=0.0):
        h = SignalHistory(direct.history_depth)
        for t in range(9):
            for s, v in (("speed", 1300.0 + t), ("airflow", 0.2), ("opacity", 1.0 + 0.1 * t),
                         ("intake_pressure", 165.0)):
                h.push(s, t, v)
            if t < 8:
                h.push("pump_position", t, 0.4 + 0.02 * t + (shift if t == 7 else 0.0))
        return h

    sub = model.submodels["speed"].net
    h = history()
    phi = np.array([h.value("speed", 7), h.value("speed", 6), h.value("pump_position", 7)])
    assert direct.speed_sensitivity(h) == pytest.approx(sub.regressor_gradient(phi)[2])
    op, d_op = direct.predict_opacity(h)
    eps = 1e-6
    fd = (direct.predict_opacity(history(eps))[0] - direct.predict_opacity(history(-eps))[0])
    assert np.isfinite(op)
    assert d_op == pytest.approx(fd / (2 * eps), rel=1e-4, abs=1e-9)
    ctrl = NeuralController(direct)
    for _ in range(5):
        command, diag = ctrl.step(1300.0, 0.2, 1.0, ReferenceWindow(1350, 1350, 1.0, 1.0))
    assert 0.0 <= command <= 1.0 and diag.updated
