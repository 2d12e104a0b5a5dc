import numpy as np
import pytest
from control_fakes import FakeModel, FakeNet, FakeSub, paper_like_model

from diesel_ros.control.direct_model import DirectModel, NeuralDirectModel, regressor_entries
from diesel_ros.control.errors import ModelInterfaceError
from diesel_ros.control.history import SignalHistory


def _history(k_now: int, depth: int = 12, seed: int = 0, pump_shift: float = 0.0):
    """Measured signals at samples 0..k_now, pump positions at 0..k_now-1."""
    rng = np.random.default_rng(seed)
    h = SignalHistory(depth)
    for t in range(k_now + 1):
        h.push("speed", t, 1200 + 50 * rng.normal())
        h.push("airflow", t, 0.1 + 0.01 * rng.normal())
        h.push("opacity", t, 2 + rng.normal())
        h.push("intake_pressure", t, 150 + 5 * rng.normal())
        if t < k_now:
            h.push("pump_position", t, 0.3 + 0.1 * rng.normal()
                   + (pump_shift if t == k_now - 1 else 0.0))
    return h


def test_regressor_order_follows_nnsysid():
    sub = FakeSub("opacity", ["pump_position", "speed"],
                  FakeNet(2, [2, 1], [3, 4], np.zeros(5)))
    assert list(regressor_entries(sub)) == [
        ("opacity", 1), ("opacity", 2), ("pump_position", 3), ("pump_position", 4), ("speed", 4)]


def test_speed_sensitivity_is_the_pump_entry_of_the_gradient():
    model = NeuralDirectModel(paper_like_model(q=0.0))
    assert isinstance(model, DirectModel)
    assert model.speed_sensitivity(_history(10)) == pytest.approx(300.0)


@pytest.mark.parametrize("delay", [1, 2, 4])
def test_opacity_prediction_and_sensitivity_match_finite_differences(delay):
    fake = paper_like_model(delay=delay, q=0.05)
    model = NeuralDirectModel(fake)
    k = 10
    op, d_op = model.predict_opacity(_history(k))
    h = _history(k)
    if delay == 1:
        # nothing to predict: Op(k) is measured, and its Jacobian is the model's one-step
        # gradient at the T(k-1) entry (as for the speed)
        assert op == h.value("opacity", k)
        phi = np.array([h.value("opacity", k - 1), h.value("pump_position", k - 1),
                        h.value("speed", k - 1), h.value("airflow", k - 1)])
        assert d_op == pytest.approx(
            fake.submodels["opacity"].net.regressor_gradient(phi)[1])
    else:
        eps = 1e-5
        op_p, _ = model.predict_opacity(_history(k, pump_shift=eps))
        op_m, _ = model.predict_opacity(_history(k, pump_shift=-eps))
        assert d_op == pytest.approx((op_p - op_m) / (2 * eps), rel=1e-5, abs=1e-8)
        # manual recursion of Op(t) = NN(Op(t-1), T(t-d), R(t-d), m(t-d)) from Op(k)
        net = fake.submodels["opacity"].net
        prev = h.value("opacity", k)
        for t in range(k + 1, k + delay):
            phi = [prev, h.value("pump_position", t - delay), h.value("speed", t - delay),
                   h.value("airflow", t - delay)]
            prev = net.predict_step(np.array(phi))
        assert op == pytest.approx(prev)
        assert d_op != 0.0


def test_structures_beyond_the_papers_hold_future_values():
    # opacity reads T(t-2) although d = 4: T(k), T(k+1) are not known yet and hold T(k-1)
    opacity = FakeSub("opacity", ["pump_position", "intake_pressure"],
                      FakeNet(2, [2, 1], [2, 1], np.array([0.5, 0.1, 10.0, 5.0, 0.01])))
    speed = FakeSub("speed", ["pump_position", "intake_pressure"],
                    FakeNet(1, [2, 1], [1, 1], np.array([0.9, 200.0, 50.0, 0.1])))
    model = NeuralDirectModel(FakeModel(4, {"speed": speed, "opacity": opacity}))
    assert model.required_signals >= {"intake_pressure", "pump_position", "opacity"}
    k = 10
    op, d_op = model.predict_opacity(_history(k))
    eps = 1e-6
    op_p, _ = model.predict_opacity(_history(k, pump_shift=eps))
    # held copies of T(k-1) count as unknown (zero sensitivity), so the analytic value
    # is the chain rule through the known regressors only
    assert np.isfinite(op) and np.isfinite(d_op)
    assert model.speed_sensitivity(_history(k)) == pytest.approx(200.0)
    assert abs(op_p - op) > 0


def test_model_without_what_the_controller_needs_is_refused():
    good = paper_like_model()
    with pytest.raises(ModelInterfaceError):
        NeuralDirectModel(FakeModel(4, {"speed": good.submodels["speed"]}))
    slow = FakeSub("speed", ["pump_position"], FakeNet(2, [1], [2], np.zeros(3)))
    with pytest.raises(ModelInterfaceError, match="nk = 1"):
        NeuralDirectModel(FakeModel(4, {"speed": slow, "opacity": good.submodels["opacity"]}))
    with pytest.raises(ModelInterfaceError):
        NeuralDirectModel(FakeModel(0, good.submodels))
    with pytest.raises(ModelInterfaceError):
        NeuralDirectModel(object())


def test_history_indexes_by_sample_and_pads_with_the_first_value():
    h = SignalHistory(3)
    for t, v in enumerate([1.0, 2.0, 3.0, 4.0]):
        h.push("speed", t, v)
    assert h.value("speed", 3) == 4.0 and h.value("speed", 1) == 2.0
    assert h.value("speed", -5) == 2.0  # older than kept: oldest kept
    with pytest.raises(IndexError):
        h.value("speed", 4)
    with pytest.raises(ValueError):
        h.push("speed", 7, 1.0)
    g = SignalHistory(5)
    g.push("opacity", 0, 9.0)
    assert g.value("opacity", -3) == 9.0
