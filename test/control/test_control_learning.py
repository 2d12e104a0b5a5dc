import math

import numpy as np
import pytest

from diesel_ros.control.errors import ControlConfigError
from diesel_ros.control.learning import (
    LearningConfig,
    factor_from_p,
    initial_factor,
    initial_p,
    p_from_factor,
    update_eq16,
    update_eq21,
    update_eq21_along,
    update_eq21_covariance,
)


def _paper(**kw):
    """The paper's law (the functions' default too; the controller's default is robust)."""
    return LearningConfig(law="paper", **kw)


def _sequence(n_weights, n_steps, seed):
    rng = np.random.default_rng(seed)
    for _ in range(n_steps):
        yield (rng.normal(), rng.normal(size=n_weights), rng.normal(), rng.normal(size=n_weights))


@pytest.mark.parametrize("two_outputs", [False, True])
def test_eq21_equals_direct_solve_of_eq16(two_outputs):
    n, cfg, eta_z = 8, _paper(p0=10.0), 0.3
    w, S = np.zeros(n), initial_factor(n, cfg)
    w16, R = np.zeros(n), np.linalg.inv(initial_p(n, cfg))  # R_0 = P0^-1
    wc, Pc = np.zeros(n), initial_p(n, cfg)
    for e_y, psi_y, e_z, psi_z in _sequence(n, 30, seed=1):
        if not two_outputs:
            e_z, psi_z = 0.0, np.zeros(n)
        w, S = update_eq21(w, S, e_y, psi_y, e_z, psi_z, 1.0, eta_z, cfg)
        wc, Pc = update_eq21_covariance(wc, Pc, e_y, psi_y, e_z, psi_z, 1.0, eta_z, cfg)
        w16, R = update_eq16(w16, R, e_y, psi_y, e_z, psi_z if two_outputs else None, 1.0, eta_z)
    np.testing.assert_allclose(w, w16, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(p_from_factor(S), np.linalg.inv(R), rtol=1e-7, atol=1e-12)
    # and the square-root form is the covariance form (today's P recursion) too
    np.testing.assert_allclose(w, wc, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(p_from_factor(S), Pc, rtol=1e-9, atol=1e-13)


@pytest.mark.parametrize("cfg", [
    _paper(),
    _paper(weighted_hessian=True),
    _paper(forgetting=0.97, trace_max=5.0, step_max=0.2),
], ids=["paper", "weighted", "guarded"])
def test_shared_direction_form_is_the_general_form(cfg):
    """update_eq21_along (Psi_y = c_y g, Psi_z = c_z g) = update_eq21 with those Psi."""
    rng = np.random.default_rng(3)
    n = 12
    w1 = w2 = rng.normal(size=n)
    S1 = S2 = initial_factor(n, cfg)
    wc, Pc = w1.copy(), initial_p(n, cfg)
    for _ in range(200):
        g = rng.normal(size=n)
        c_y, c_z, e_y, e_z = rng.normal(size=4)
        w1, S1, trace = update_eq21_along(w1, S1, g, e_y, c_y, e_z, c_z, 1.0, 0.6, cfg)
        w2, S2 = update_eq21(w2, S2, e_y, c_y * g, e_z, c_z * g, 1.0, 0.6, cfg)
        wc, Pc = update_eq21_covariance(wc, Pc, e_y, c_y * g, e_z, c_z * g, 1.0, 0.6, cfg)
        assert trace == pytest.approx(np.trace(p_from_factor(S1)), rel=1e-12)
    np.testing.assert_allclose(w1, w2, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(p_from_factor(S1), p_from_factor(S2), rtol=1e-9, atol=1e-14)
    np.testing.assert_allclose(w1, wc, rtol=1e-8, atol=1e-11)
    np.testing.assert_allclose(p_from_factor(S1), Pc, rtol=1e-8, atol=1e-13)


def test_weighted_hessian_variant_matches_weighted_eq16():
    """weighted_hessian: the Gauss-Newton step of the weighted criterion (20).

    With J = eta_y e_y^2 + eta_z e_z^2, R_t = R_{t-1} + eta_y Psi_y Psi_y^T + eta_z Psi_z Psi_z^T
    and the gradient eta_y e_y Psi_y + eta_z e_z Psi_z: eq. (16) on sqrt(eta) e and
    sqrt(eta) Psi with unit weights. Weights and P must both follow it.
    """
    n, eta_y, eta_z = 6, 0.7, 0.5
    cfg = _paper(p0=5.0, weighted_hessian=True)
    w, S = np.zeros(n), initial_factor(n, cfg)
    w16, R = np.zeros(n), np.eye(n) / 5.0
    plain_w = np.zeros(n)
    plain_S = initial_factor(n, cfg)
    for e_y, psi_y, e_z, psi_z in _sequence(n, 20, seed=2):
        w, S = update_eq21(w, S, e_y, psi_y, e_z, psi_z, eta_y, eta_z, cfg)
        sy, sz = np.sqrt(eta_y), np.sqrt(eta_z)
        w16, R = update_eq16(w16, R, sy * e_y, sy * psi_y, sz * e_z, sz * psi_z, 1.0, 1.0)
        plain_w, plain_S = update_eq21(plain_w, plain_S, e_y, psi_y, e_z, psi_z, eta_y, eta_z,
                                       _paper(p0=5.0))
    P, plain_P = p_from_factor(S), p_from_factor(plain_S)
    np.testing.assert_allclose(w, w16, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(P, np.linalg.inv(R), rtol=1e-7, atol=1e-12)
    # and it is a different law from the paper's (unweighted P updates)
    assert not np.allclose(P, plain_P) and not np.allclose(w, plain_w)


def test_inputs_are_not_modified():
    w, S = np.zeros(3), np.eye(3)
    update_eq21(w, S, 1.0, np.ones(3), 1.0, np.ones(3), 1.0, 1.0)
    update_eq21_along(w, S, np.ones(3), 1.0, 1.0, 1.0, 1.0, 1.0, 1.0)
    np.testing.assert_array_equal(w, np.zeros(3))
    np.testing.assert_array_equal(S, np.eye(3))


_GUARDED = _paper(forgetting=0.99, trace_max=710.0, step_max=1.0)


@pytest.mark.parametrize(
    ("cfg", "steps"),
    [(_paper(), 100_000), (_GUARDED, 100_000),
     (_paper(forgetting=0.95, trace_max=50.0, weighted_hessian=True), 100_000)],
    ids=["paper", "guarded", "forgetting-weighted"],
)
def test_100000_noisy_updates_stay_finite(cfg, steps):
    """Heavy-tailed errors, sensitivities over 8 decades: P stays finite and SPD.

    With forgetting and the trace bound, P grows in the directions the data leave
    unexcited and shrinks in the others, the case the covariance form of eq. (21)
    breaks under (round-off makes P indefinite, then the weights blow up).
    """
    n, refused = 71, 0
    rng = np.random.default_rng(0)
    w, S = rng.normal(size=n), initial_factor(n, cfg)
    psi = rng.normal(size=(1000, n)) * rng.lognormal(0, 2, size=(1000, 1))
    errors = rng.standard_cauchy(size=(1000, 2))
    for t in range(steps):
        i = t % 1000
        out = update_eq21(w, S, errors[i, 0], psi[i], errors[i, 1], psi[(i * 7) % 1000],
                          1.0, 0.8, cfg)
        if out is None:
            refused += 1
        else:
            w, S = out
    P = p_from_factor(S)
    assert refused == 0
    assert np.all(np.isfinite(w)) and np.all(np.isfinite(P))
    assert np.trace(P) <= min(n * cfg.p0, cfg.trace_max) * (1 + 1e-9) or cfg.forgetting < 1
    assert np.trace(P) <= cfg.trace_max * (1 + 1e-9)
    eig = np.linalg.eigvalsh(P)
    assert eig.min() > -1e-12 * max(eig.max(), 1.0)


def test_controller_form_stays_finite_under_forgetting():
    """The controller's update (one direction per sample) under the same stress."""
    n = 71
    rng = np.random.default_rng(1)
    w, S = rng.normal(size=n), initial_factor(n, _GUARDED)
    g = rng.normal(size=(1000, n)) * rng.lognormal(0, 2, size=(1000, 1))
    c = rng.standard_cauchy(size=(1000, 4))
    for t in range(50_000):
        i = t % 1000
        out = update_eq21_along(w, S, g[i], c[i, 0], c[i, 1], c[i, 2], c[i, 3], 1.0, 0.8,
                                _GUARDED)
        assert out is not None
        w, S, trace = out
    P = p_from_factor(S)
    assert np.all(np.isfinite(w)) and trace <= 710.0 * (1 + 1e-12)
    eig = np.linalg.eigvalsh(P)
    assert eig.min() > -1e-12 * eig.max()


def test_step_bound_and_trace_bound():
    cfg = _paper(step_max=0.1, trace_max=2.0, forgetting=0.5)
    w, S = update_eq21(np.zeros(4), np.eye(4), 100.0, np.ones(4), 0.0, np.zeros(4), 1.0, 0.0,
                       cfg)
    assert np.linalg.norm(w) == pytest.approx(0.1)
    assert np.trace(p_from_factor(S)) <= 2.0 + 1e-12
    w, S, trace = update_eq21_along(np.zeros(4), np.eye(4), np.ones(4), 100.0, 1.0, 0.0, 0.0,
                                    1.0, 0.0, cfg)
    assert np.linalg.norm(w) == pytest.approx(0.1)
    assert trace == pytest.approx(2.0) and np.trace(p_from_factor(S)) == pytest.approx(2.0)


def test_non_finite_step_is_refused():
    assert update_eq21(np.zeros(2), np.eye(2), np.inf, np.ones(2), 0.0, np.zeros(2)) is None
    assert update_eq21_along(np.zeros(2), np.eye(2), np.ones(2), np.inf, 1.0, 0.0, 0.0) is None
    assert update_eq21_along(np.zeros(2), np.eye(2), np.ones(2) * 1e200, 1.0, 1e200,
                             0.0, 0.0) is None


def test_factor_round_trip_and_bad_p():
    rng = np.random.default_rng(4)
    A = rng.normal(size=(5, 5))
    P = A @ A.T + 0.1 * np.eye(5)
    np.testing.assert_allclose(p_from_factor(factor_from_p(P)), P, rtol=1e-12, atol=1e-12)
    singular = np.outer(A[0], A[0])  # rank one: no Cholesky factor, a valid P all the same
    np.testing.assert_allclose(p_from_factor(factor_from_p(singular)), singular, atol=1e-10)
    for bad in (np.array([[1.0, 2.0], [0.0, 1.0]]), -np.eye(2), np.full((2, 2), math.nan),
                np.ones(3)):
        with pytest.raises(ControlConfigError):
            factor_from_p(bad)


def test_config_is_validated():
    for bad in ({"p0": 0.0}, {"forgetting": 1.5}, {"trace_max": -1.0}, {"step_max": 0.0},
                {"law": "newton"}, {"output_step_max": 0.0}, {"trust_radius": -1.0}):
        with pytest.raises(ControlConfigError):
            LearningConfig(**bad)


def test_general_form_refuses_the_robust_law():
    with pytest.raises(ControlConfigError, match="update_eq21_along"):
        update_eq21(np.zeros(2), np.eye(2), 1.0, np.ones(2), 0.0, np.zeros(2),
                    config=LearningConfig(law="robust"))


def test_robust_law_keeps_p_of_the_weighted_hessian_and_bounds_the_step():
    """Robust: P as eq. (21) with the weighted Hessian; the step shrunk, never enlarged."""
    rng = np.random.default_rng(5)
    n, eta_z = 10, 4.0
    robust = LearningConfig(law="robust", output_step_max=0.01, trust_radius=0.02)
    weighted = _paper(weighted_hessian=True)
    w_r = rng.normal(size=n)
    S_r = S_w = initial_factor(n, robust)
    bound_hit = 0
    for _ in range(300):
        g = rng.normal(size=n)
        c_y, c_z, e_y, e_z = rng.normal(size=4) * [1.0, 3.0, 1.0, 1.0]
        w_full, S_w, _ = update_eq21_along(w_r, S_w, g, e_y, c_y, e_z, c_z, 1.0, eta_z, weighted)
        w_new, S_r, _ = update_eq21_along(w_r, S_r, g, e_y, c_y, e_z, c_z, 1.0, eta_z, robust)
        step, full = w_new - w_r, w_full - w_r
        # the same direction, a fraction of the length
        ratio = float(step @ full) / float(full @ full)
        np.testing.assert_allclose(step, ratio * full, rtol=1e-9, atol=1e-15)
        assert 0.0 < ratio <= 1.0 + 1e-12
        bound_hit += ratio < 1.0 - 1e-9
        assert abs(float(g @ step)) <= 0.01 * (1 + 1e-9)
        assert np.linalg.norm(step) <= 0.02 * max(np.linalg.norm(w_r), 1.0) * (1 + 1e-9)
        w_r = w_new
    np.testing.assert_allclose(p_from_factor(S_r), p_from_factor(S_w), rtol=1e-9, atol=1e-15)
    assert bound_hit > 100  # the bounds did act in this test


@pytest.mark.parametrize("side", [1.0, -1.0])
def test_robust_law_after_a_saturated_command_steps_from_the_limit(side):
    """Past a pump limit by s, a step back moves the output by s + (the bound, at most).

    Without ``project_saturated`` the whole move, the part beyond the limit included, is
    bounded by ``output_step_max``; a step that would push further out is not enlarged.
    """
    rng = np.random.default_rng(11)
    n, bound = 12, 0.05
    projected = LearningConfig(law="robust", output_step_max=bound, trust_radius=1e9,
                               project_saturated=True)
    bounded = LearningConfig(law="robust", output_step_max=bound, trust_radius=1e9,
                             project_saturated=False)
    seen = {"back": 0, "out": 0}
    for _ in range(200):
        w, g = rng.normal(size=n), rng.normal(size=n)
        S = initial_factor(n, projected)
        e_y, c_y = rng.normal(size=2)
        s = side * float(rng.uniform(0.01, 0.5))
        w_p, _, _ = update_eq21_along(w, S, g, e_y, c_y, 0.0, 0.0, 1.0, 0.0, projected, s)
        w_b, _, _ = update_eq21_along(w, S, g, e_y, c_y, 0.0, 0.0, 1.0, 0.0, bounded, s)
        w_0, _, _ = update_eq21_along(w, S, g, e_y, c_y, 0.0, 0.0, 1.0, 0.0, projected)
        assert not LearningConfig().project_saturated  # the default bounds the whole move
        moved, moved_b = float(g @ (w_p - w)), float(g @ (w_b - w))
        assert abs(moved_b) <= bound * (1 + 1e-9)
        np.testing.assert_array_equal(w_b, w_0)  # unsaturated: the option changes nothing
        if s * moved < 0.0:  # back toward the range: the limit's gap, then the bound
            seen["back"] += 1
            full = abs(float(g @ (w_0 - w))) / min(1.0, bound / abs(float(g @ (w_0 - w))))
            assert abs(moved) == pytest.approx(abs(s) + min(full, bound), rel=1e-9)
        else:
            seen["out"] += 1
            np.testing.assert_array_equal(w_p, w_b)
    assert seen["back"] > 20 and seen["out"] > 20
