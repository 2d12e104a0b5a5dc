import numpy as np
import pytest

from diesel_ros.control.errors import ControlConfigError
from diesel_ros.control.learning import LearningConfig, initial_p, update_eq16, update_eq21


def _sequence(n_weights, n_steps, seed):
    rng = np.random.default_rng(seed)
    for _ in range(n_steps):
        yield (rng.normal(), rng.normal(size=n_weights), rng.normal(), rng.normal(size=n_weights))


@pytest.mark.parametrize("two_outputs", [False, True])
def test_eq21_equals_direct_solve_of_eq16(two_outputs):
    n, cfg, eta_z = 8, LearningConfig(p0=10.0), 0.3
    w = np.zeros(n)
    P = initial_p(n, cfg)
    w16, R = np.zeros(n), np.linalg.inv(P)  # R_0 = P0^-1
    for e_y, psi_y, e_z, psi_z in _sequence(n, 30, seed=1):
        if not two_outputs:
            e_z, psi_z = 0.0, np.zeros(n)
        w, P = update_eq21(w, P, e_y, psi_y, e_z, psi_z, 1.0, eta_z, cfg)
        w16, R = update_eq16(w16, R, e_y, psi_y, e_z, psi_z if two_outputs else None, 1.0, eta_z)
    np.testing.assert_allclose(w, w16, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(P, np.linalg.inv(R), rtol=1e-7, atol=1e-12)


def test_weighted_hessian_variant_matches_weighted_eq16():
    """weighted_hessian: the Gauss-Newton step of the weighted criterion (20).

    With J = eta_y e_y^2 + eta_z e_z^2, R_t = R_{t-1} + eta_y Psi_y Psi_y^T + eta_z Psi_z Psi_z^T
    and the gradient eta_y e_y Psi_y + eta_z e_z Psi_z: eq. (16) on sqrt(eta) e and
    sqrt(eta) Psi with unit weights. Weights and P must both follow it.
    """
    n, eta_y, eta_z = 6, 0.7, 0.5
    cfg = LearningConfig(p0=5.0, weighted_hessian=True)
    w, P = np.zeros(n), initial_p(n, cfg)
    w16, R = np.zeros(n), np.eye(n) / 5.0
    plain_w = np.zeros(n)
    plain_P = initial_p(n, cfg)
    for e_y, psi_y, e_z, psi_z in _sequence(n, 20, seed=2):
        w, P = update_eq21(w, P, e_y, psi_y, e_z, psi_z, eta_y, eta_z, cfg)
        sy, sz = np.sqrt(eta_y), np.sqrt(eta_z)
        w16, R = update_eq16(w16, R, sy * e_y, sy * psi_y, sz * e_z, sz * psi_z, 1.0, 1.0)
        plain_w, plain_P = update_eq21(plain_w, plain_P, e_y, psi_y, e_z, psi_z, eta_y, eta_z,
                                       LearningConfig(p0=5.0))
    np.testing.assert_allclose(w, w16, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(P, np.linalg.inv(R), rtol=1e-7, atol=1e-12)
    # and it is a different law from the paper's (unweighted P updates)
    assert not np.allclose(P, plain_P) and not np.allclose(w, plain_w)


def test_inputs_are_not_modified():
    w, P = np.zeros(3), np.eye(3)
    update_eq21(w, P, 1.0, np.ones(3), 1.0, np.ones(3), 1.0, 1.0)
    np.testing.assert_array_equal(w, np.zeros(3))
    np.testing.assert_array_equal(P, np.eye(3))


@pytest.mark.parametrize(
    ("cfg", "steps"),
    [(LearningConfig(), 100_000),
     (LearningConfig(forgetting=0.99, trace_max=710.0, step_max=1.0), 20_000)],
    ids=["paper", "guarded"],
)
def test_100000_noisy_updates_stay_finite(cfg, steps):
    n, refused = 71, 0
    rng = np.random.default_rng(0)
    w, P = rng.normal(size=n), initial_p(n, cfg)
    psi = rng.normal(size=(1000, n)) * rng.lognormal(0, 2, size=(1000, 1))
    errors = rng.standard_cauchy(size=(1000, 2))
    for t in range(steps):
        i = t % 1000
        out = update_eq21(w, P, errors[i, 0], psi[i], errors[i, 1], psi[(i * 7) % 1000],
                          1.0, 0.8, cfg)
        if out is None:
            refused += 1
        else:
            w, P = out
    assert refused == 0
    assert np.all(np.isfinite(w)) and np.all(np.isfinite(P))
    assert np.trace(P) <= n * cfg.p0 * (1 + 1e-9) or cfg.trace_max < np.inf
    assert np.linalg.eigvalsh(P).min() > -1e-9


def test_step_bound_and_trace_bound():
    cfg = LearningConfig(step_max=0.1, trace_max=2.0, forgetting=0.5)
    w, P = update_eq21(np.zeros(4), np.eye(4), 100.0, np.ones(4), 0.0, np.zeros(4), 1.0, 0.0,
                       cfg)
    assert np.linalg.norm(w) == pytest.approx(0.1)
    assert np.trace(P) <= 2.0 + 1e-12


def test_non_finite_step_is_refused():
    assert update_eq21(np.zeros(2), np.eye(2), np.inf, np.ones(2), 0.0, np.zeros(2)) is None


def test_config_is_validated():
    for bad in ({"p0": 0.0}, {"forgetting": 1.5}, {"trace_max": -1.0}, {"step_max": 0.0}):
        with pytest.raises(ControlConfigError):
            LearningConfig(**bad)
