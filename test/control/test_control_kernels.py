"""The compiled per-sample maths (control/kernels*.py) against the numpy reference."""

import math

import numpy as np
import pytest
from control_fakes import paper_like_model

from diesel_ros.control import kernels
from diesel_ros.control.controller import ControllerConfig, NeuralController, ReferenceWindow
from diesel_ros.control.direct_model import NeuralDirectModel
from diesel_ros.control.errors import ControlConfigError
from diesel_ros.control.history import SignalHistory
from diesel_ros.control.kernels_model import (
    FLOAT_FIELDS,
    INT_FIELDS,
    RingHistory,
    SampleArena,
    pack_direct_model,
    predict,
)
from diesel_ros.control.learning import LearningConfig, update_eq21_along
from diesel_ros.control.network import ControllerNetwork, NetworkConfig
from diesel_ros.control.surrogate import paper_structure_model

pytestmark = pytest.mark.skipif(not kernels.COMPILED, reason="kernels run compiled only")

REFS = ReferenceWindow(1550.0, 1560.0, 1.0, 1.0)


def _close(a, b, tol=1e-12):
    """Equal to ``tol`` relative to the larger magnitude (absolute below 1)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    scale = max(1.0, float(np.abs(b).max(initial=0.0)))
    return float(np.abs(a - b).max(initial=0.0)) <= tol * scale


def _well_conditioned_factor(rng, n):
    """A Cholesky factor of an SPD matrix with eigenvalues in [1, 10]."""
    q, _ = np.linalg.qr(rng.normal(size=(n, n)))
    P = (q * rng.uniform(1.0, 10.0, n)) @ q.T
    return np.ascontiguousarray(np.linalg.cholesky((P + P.T) / 2))


LAWS = [
    LearningConfig(law="robust"),
    LearningConfig(law="robust", trust_radius=1e-3, output_step_max=1e-3),
    LearningConfig(law="paper"),
    LearningConfig(law="paper", weighted_hessian=True),
    LearningConfig(law="paper", forgetting=0.98, trace_max=50.0, step_max=0.05),
    LearningConfig(law="robust", forgetting=0.99, trace_max=300.0),
]


@pytest.mark.parametrize("cfg", LAWS, ids=range(len(LAWS)))
@pytest.mark.parametrize("n", [71, 101, 6])
def test_eq21_kernel_equals_update_eq21_along(cfg, n):
    rng = np.random.default_rng(n)
    for _ in range(20):
        w, g = rng.normal(size=n), rng.normal(size=n)
        S = _well_conditioned_factor(rng, n)
        e_y, c_y, e_z, c_z = rng.normal(size=4)
        eta_z = float(rng.uniform(0, 3))
        ref = update_eq21_along(w, S, g, e_y, c_y, e_z, c_z, 1.0, eta_z, cfg)
        got = kernels.eq21_along(w, S, g, e_y, c_y, e_z, c_z, 1.0, eta_z, cfg)
        assert ref is not None and got is not None
        assert _close(got[0], ref[0]) and _close(got[1], ref[1])
        assert math.isclose(got[2], ref[2], rel_tol=1e-12)


@pytest.mark.parametrize("bad", ["nan_error", "inf_weights", "huge_factor"])
def test_eq21_kernel_refuses_what_the_reference_refuses(bad):
    rng = np.random.default_rng(1)
    n = 12
    w, g, S = rng.normal(size=n), rng.normal(size=n), _well_conditioned_factor(rng, n)
    e_y = math.nan if bad == "nan_error" else 0.3
    if bad == "inf_weights":
        g[3] = math.inf
    if bad == "huge_factor":
        S = S * 1e200
    for cfg in (LearningConfig(law="paper"), LearningConfig(law="robust")):
        assert update_eq21_along(w, S, g, e_y, 0.5, 0.1, 0.2, 1.0, 0.5, cfg) is None
        assert kernels.eq21_along(w, S, g, e_y, 0.5, 0.1, 0.2, 1.0, 0.5, cfg) is None


@pytest.mark.parametrize("sat_prev", [1.0, -1.0])
def test_eq21_kernel_saturation_rule_keeps_only_updates_back_into_range(sat_prev):
    rng = np.random.default_rng(2)
    n = 20
    law = kernels.law_vector(LearningConfig(law="paper"))
    outcomes = set()
    for _ in range(40):
        w, g, S = rng.normal(size=n), rng.normal(size=n), _well_conditioned_factor(rng, n)
        e_y, c_y = rng.normal(size=2)
        w_k, S_new, out = w.copy(), np.empty_like(S), np.zeros(2)
        status = kernels.eq21_kernel(w_k, S, S_new, g, np.empty((3, n)), e_y, c_y, 0.0, 0.0,
                                     1.0, 0.0, law, sat_prev, out)
        ref = update_eq21_along(w, S, g, e_y, c_y, 0.0, 0.0, 1.0, 0.0,
                                LearningConfig(law="paper"))
        back_into_range = sat_prev * float(g @ (ref[0] - w)) < 0.0
        outcomes.add(back_into_range)
        if back_into_range:
            assert status == kernels.INSTALLED and _close(w_k, ref[0])
        else:
            assert status == kernels.REFUSED and np.array_equal(w_k, w)
    assert outcomes == {True, False}  # both branches were exercised


@pytest.mark.parametrize("inputs", ["paper", "extended"])
def test_command_kernel_equals_network_output_and_gradient(inputs):
    rng = np.random.default_rng(3)
    net = ControllerNetwork(NetworkConfig(inputs=inputs, hidden=7, seed=4))
    centre, inv_scale = net.scaling
    for _ in range(50):
        net.set_weights(rng.normal(size=net.n_weights))
        raw = centre + rng.normal(size=net.n_inputs) / inv_scale
        u_ref, g_ref = net.output_and_gradient(raw)
        x, grad = np.empty(net.n_inputs), np.empty(net.n_weights)
        u = kernels.command_kernel(net.w, 7, raw, centre, inv_scale, x, grad)
        assert math.isclose(u, u_ref, rel_tol=1e-12, abs_tol=1e-12)
        assert _close(grad, g_ref)


def _random_history(rng, hist, n, pressure=True):
    for t in range(n):
        hist.push("speed", t, 1500 + 100 * rng.normal())
        hist.push("airflow", t, 0.2 + 0.02 * rng.normal())
        hist.push("opacity", t, 3 + rng.normal())
        if pressure:
            hist.push("intake_pressure", t, 180 + 10 * rng.normal())
        if t < n - 1:  # T(k) is not known yet at sample k
            hist.push("pump_position", t, rng.uniform(0.1, 0.9))


def _identified_model():
    ident = pytest.importorskip("diesel_ros.identification")
    from diesel_ros.system.share import default_model

    return ident.load_model(default_model())


@pytest.mark.parametrize("which", ["surrogate-d1", "surrogate-d2", "surrogate-d4",
                                   "surrogate-d6", "identified"])
def test_model_kernel_equals_neural_direct_model(which):
    if which == "identified":
        model = NeuralDirectModel(_identified_model())
    else:
        delay = int(which.rsplit("d", 1)[1])
        model = NeuralDirectModel(paper_structure_model(delay=delay, seed=delay))
    pack = pack_direct_model(model)
    assert pack is not None
    rng = np.random.default_rng(5)
    for n in (2, 3, 4, model.history_depth + 5):  # k >= 1: T(k-1) is known
        hist = RingHistory(model.history_depth + 2)
        _random_history(rng, hist, n)
        op, d_op = model.predict_opacity(hist)
        d_speed = model.speed_sensitivity(hist)
        got = predict(pack, hist)
        assert math.isclose(got[0], op, rel_tol=1e-12, abs_tol=1e-12)
        assert math.isclose(got[1], d_op, rel_tol=1e-12, abs_tol=1e-12)
        assert math.isclose(got[2], d_speed, rel_tol=1e-12, abs_tol=1e-12)


def test_models_without_raw_weight_arrays_keep_the_python_route():
    assert pack_direct_model(NeuralDirectModel(paper_like_model())) is None


def test_ring_history_reads_as_signal_history():
    rng = np.random.default_rng(6)
    ring, plain = RingHistory(4), SignalHistory(4)
    for h in (ring, plain):
        assert not h.has("speed")
    for t in range(9):
        for name in ("speed", "pump_position"):
            v = float(rng.normal())
            ring.push(name, t, v)
            plain.push(name, t, v)
        for name in ("speed", "pump_position"):
            assert ring.latest(name) == plain.latest(name) == t
            assert list(ring.buffer(name)) == list(plain.buffer(name))
            for q in range(-3, t + 1):
                assert ring.value(name, q) == plain.value(name, q)
            np.testing.assert_array_equal(ring.window(name, t, 6), plain.window(name, t, 6))
    for h in (ring, plain):
        with pytest.raises(IndexError):
            h.value("speed", 9)
        with pytest.raises(ValueError):
            h.push("speed", 11, 0.0)
        with pytest.raises(KeyError):
            h.latest("airflow")
        h.clear()
        assert not h.has("speed")
        h.push("speed", 100, 1.0)  # a new run may start anywhere
        assert h.value("speed", 50) == 1.0


def _twins(model, cfg):
    """The same controller twice: compiled and the numpy reference."""
    fast, ref = NeuralController(model, cfg), NeuralController(model, cfg)
    ref.compiled = False
    assert fast.compiled
    return fast, ref


def _same_sample(fast, ref, *args):
    ca, da = fast.step(*args)
    cb, db = ref.step(*args)
    assert (da.updated, da.saturated, da.k) == (db.updated, db.saturated, db.k)
    for name in da.__slots__:
        assert math.isclose(getattr(da, name), getattr(db, name), rel_tol=1e-11,
                            abs_tol=1e-12), name
    return ca, cb


@pytest.mark.parametrize("law", ["robust", "paper"])
@pytest.mark.parametrize("inputs", ["paper", "extended"])
@pytest.mark.parametrize("model", ["surrogate", "fake"])
@pytest.mark.parametrize("smoothing", [0.0, 0.65])
def test_compiled_step_equals_reference_on_random_samples(law, inputs, model, smoothing):
    direct = NeuralDirectModel(paper_structure_model(seed=1) if model == "surrogate"
                               else paper_like_model(delay=3, q=0.05))
    cfg = ControllerConfig(network=NetworkConfig(inputs=inputs, opacity_smoothing=smoothing),
                           learning=LearningConfig(law=law), eta_op=0.7,
                           opacity_penalty="excess" if inputs == "paper" else "two_sided")
    fast, ref = _twins(direct, cfg)
    assert (fast._pack is None) == (model == "fake")
    rng = np.random.default_rng(7)
    for i in range(300):
        pressure = 180 + rng.normal() if inputs == "extended" else None
        args = (1500 + 60 * rng.normal(), 0.2 + 0.01 * rng.normal(), 2 + rng.random(),
                REFS, pressure)
        ca, cb = _same_sample(fast, ref, *args)
        assert abs(ca - cb) <= 1e-12, i
        if i == 150:  # live changes between samples reach both
            for c in (fast, ref):
                c.eta_op, c.learning = 2.0, False
        if i == 170:
            for c in (fast, ref):
                c.learning = True
    assert _close(fast.weights, ref.weights) and _close(fast.factor, ref.factor)
    assert fast.skipped_updates == ref.skipped_updates


# (law, eta_Op, tolerance on T). The paper's law at eta_Op 0.8 drives the pump bang-bang
# between its limits with weight steps of norm ~1 per sample; there any difference in the
# last bit grows tenfold per sample (compiled and reference part after ~50 samples, as two
# numpy runs on different BLAS kernels do): not a case two summation orders can agree on.
# At eta_Op 3 the robust law amplifies the last bits too, far less (4e-11 after 300).
CLOSED_LOOPS = [("robust", 0.8, 1e-12), ("robust", 3.0, 1e-10), ("paper", 0.0, 1e-12),
                ("paper", 0.2, 1e-10)]


@pytest.mark.parametrize(("law", "eta_op", "tol"), CLOSED_LOOPS)
@pytest.mark.parametrize("inputs", ["paper", "extended"])
def test_compiled_closed_loop_gives_the_reference_commands(law, eta_op, tol, inputs):
    from diesel_ros.control.runner import run_closed_loop
    from diesel_ros.identification.plant import NeuralEnginePlant
    from diesel_ros.signals.reference import acceleration_profile

    model = _identified_model()
    profile = acceleration_profile(model.sample_time)
    cfg = ControllerConfig(network=NetworkConfig(inputs=inputs),
                           learning=LearningConfig(law=law), eta_op=eta_op)
    runs = []
    for compiled in (True, False):
        ctrl = NeuralController(NeuralDirectModel(model), cfg)
        ctrl.compiled = compiled
        runs.append(run_closed_loop(NeuralEnginePlant(model, model.sample_time, 0.3), ctrl,
                                    profile, 300))
    fast, ref = runs
    assert np.abs(fast["pump_position"] - ref["pump_position"]).max() <= tol
    assert np.ptp(ref["pump_position"]) > 0.05  # the loop did move the pump
    assert np.abs(fast["update_norm"] - ref["update_norm"]).max() <= 1e3 * tol


def test_compiled_step_refuses_a_history_pushed_out_of_order():
    fast, _ = _twins(NeuralDirectModel(paper_structure_model()), ControllerConfig())
    fast.step(1500.0, 0.2, 2.0, REFS)
    fast.history.push("speed", 1, 1500.0)  # the next sample's speed, pushed behind its back
    with pytest.raises(ValueError, match="not 0"):
        fast.step(1500.0, 0.2, 2.0, REFS)


@pytest.mark.parametrize("project", [True, False])
def test_eq21_kernel_projected_saturated_step_is_the_reference(project):
    rng = np.random.default_rng(7)
    n = 16
    cfg = LearningConfig(law="robust", output_step_max=0.05, project_saturated=project)
    installed = 0
    for _ in range(60):
        w, g, S = rng.normal(size=n), rng.normal(size=n), _well_conditioned_factor(rng, n)
        e_y, c_y, e_z, c_z = rng.normal(size=4)
        s = float(rng.choice([-1.0, 1.0]) * rng.uniform(0.01, 0.8))
        ref = update_eq21_along(w, S, g, e_y, c_y, e_z, c_z, 1.0, 0.7, cfg, s)
        got = kernels.eq21_along(w, S, g, e_y, c_y, e_z, c_z, 1.0, 0.7, cfg, s)
        if s * float(g @ (ref[0] - w)) >= 0.0:
            assert got is None  # the saturation rule refuses a step further out
            continue
        installed += 1
        assert _close(got[0], ref[0]) and _close(got[1], ref[1])
    assert installed > 10


def _potter_one_loop(src, h, a):
    """_potter as one loop per row (its form before the split), in plain Python floats.

    Python floats are IEEE doubles and the compiled kernels contract no multiply-add,
    so the split kernel must give exactly these bits.
    """
    n = len(src)
    S_new, Ph = [[0.0] * n for _ in range(n)], [0.0] * n
    t = [0.0] * 4
    m4 = n - n % 4
    for i in range(n):
        acc = [0.0] * 4
        for j in range(m4):
            acc[j % 4] += src[i][j] * h[j]
        for j in range(m4, n):
            acc[0] += src[i][j] * h[j]
        Ph[i] = (acc[0] + acc[1]) + (acc[2] + acc[3])
        aph = a * Ph[i]
        for j in range(n):
            S_new[i][j] = src[i][j] - aph * h[j]
            t[j % 4 if j < m4 else 0] += S_new[i][j] * S_new[i][j]
    return np.array(S_new), np.array(Ph), (t[0] + t[1]) + (t[2] + t[3])


@pytest.mark.parametrize("n", [71, 7, 6, 1])
def test_potter_gives_the_bits_of_its_one_loop_form(n):
    rng = np.random.default_rng(n)
    src, h = _well_conditioned_factor(rng, n), rng.normal(size=n)
    a = 0.37
    want_S, want_Ph, want_trace = _potter_one_loop(src.tolist(), h.tolist(), a)
    S_new, Ph = np.empty_like(src), np.empty(n)
    trace = kernels._potter(src, S_new, h, Ph, a)
    assert np.array_equal(S_new, want_S) and np.array_equal(Ph, want_Ph)
    assert trace == want_trace
    in_place = src.copy()  # with forgetting, the source is the output buffer itself
    assert kernels._potter(in_place, in_place, h, Ph, a) == want_trace
    assert np.array_equal(in_place, want_S)


def test_switching_routes_between_samples_hands_over_the_state():
    """The fused kernel reads S, dU/dW and the history from the controller's arena: the
    numpy route must update them in place, so a run switching routes stays on the
    reference's commands."""
    direct = NeuralDirectModel(paper_structure_model(seed=2))
    switching, ref = _twins(direct, ControllerConfig(
        eta_op=0.6, network=NetworkConfig(opacity_smoothing=0.5)))
    rng = np.random.default_rng(9)
    for i in range(120):
        switching.compiled = (i // 5) % 2 == 0
        args = (1500 + 60 * rng.normal(), 0.2 + 0.01 * rng.normal(), 2 + rng.random(), REFS)
        ca, cb = _same_sample(switching, ref, *args)
        assert abs(ca - cb) <= 1e-12, i
    assert _close(switching.weights, ref.weights) and _close(switching.factor, ref.factor)
    switching.compiled = True
    assert switching.step(*args)[1].updated  # the fused route learns on from there


@pytest.mark.parametrize("compiled", [True, False])
@pytest.mark.parametrize("a", [0.0, 0.65])
def test_nn_u_reads_and_learns_on_the_smoothed_opacity_prediction(compiled, a):
    """network.opacity_smoothing: x(k) = (1 - a) Op_hat(k+d-1) + a x(k-1), x(0) = Op_hat(0),
    is NN_U's fifth input and the opacity error of eq. (21); the diagnostics keep Op_hat.
    The command of a sample is NN_U of its inputs with the weights after its update."""
    direct = NeuralDirectModel(paper_structure_model(seed=3))
    eta = 0.5
    ctrl = NeuralController(direct, ControllerConfig(
        eta_op=eta, network=NetworkConfig(opacity_smoothing=a)))
    ctrl.compiled = compiled
    rng = np.random.default_rng(4)
    x_op, prev_speed, moved, updates = 0.0, 0.0, 0.0, 0
    for k in range(40):
        speed = 1500 + 60 * rng.normal()
        _, diag = ctrl.step(speed, 0.2, 2 + 20 * rng.random(), REFS)
        op_hat = diag.opacity_predicted
        x_op = op_hat if k == 0 else (1 - a) * op_hat + a * x_op
        x = (REFS.speed_next, speed, prev_speed if k else speed, REFS.opacity_next, x_op)
        assert diag.command_unsaturated == pytest.approx(ctrl.net.output(x), abs=1e-12), k
        if k > 0:
            e_z = (REFS.opacity - x_op) / ctrl.config.network.opacity_scale
            assert diag.opacity_error_sq_weighted == pytest.approx(eta * e_z * e_z,
                                                                   rel=1e-12), k
        updates += diag.updated
        moved = max(moved, abs(x_op - op_hat))
        prev_speed = speed
    assert updates > 10  # it did learn (updates after a saturated command may be refused)
    assert (moved > 1.0) == (a > 0)  # the predictions did move, and the input lagged them


def test_opacity_smoothing_outside_zero_to_one_is_refused():
    for bad in (-0.1, 1.0, float("nan")):
        with pytest.raises(ControlConfigError, match="opacity_smoothing"):
            NetworkConfig(opacity_smoothing=bad)


def test_sample_arena_views_share_its_buffers_and_ring_storage_is_checked():
    arena = SampleArena({name: (2, 3) for name in FLOAT_FIELDS + INT_FIELDS})
    v, ring = arena.view("values"), arena.view("ring")
    assert np.shares_memory(v, arena.floats) and np.shares_memory(ring, arena.ints)
    v[1, 2], ring[0, 1] = 4.5, 7
    assert 4.5 in arena.floats and 7 in arena.ints
    with pytest.raises(ValueError, match="storage"):
        RingHistory(3, storage=(np.zeros((5, 4)), np.zeros((2, 5), dtype=np.int64)))
    with pytest.raises(ValueError, match="shapes of"):
        SampleArena({"values": (5, 3)})
