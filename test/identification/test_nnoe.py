"""NNOE: gradient through the recursion, simulation, recovery of a known system, errors."""

from __future__ import annotations

import numpy as np
import pytest
from ident_synthetic import aprbs_like, known_nnoe

from diesel_ros.identification import NNOE, IdentificationError, NotFittedError
from diesel_ros.nnsysid.problems import OutputErrorProblem, input_regressors


def _oe_problem(na, nb, nk, hidden, n=300, seed=0, newton=True):
    """The output-error problem NNOE.fit solves, built from the public parts (data ~ 1)."""
    net = NNOE(na, nb, nk, hidden)
    u = aprbs_like(n, len(nb), seed=seed)
    y = np.sin(np.cumsum(u[:, 0])) + 0.1 * np.random.default_rng(seed).normal(size=n)
    L = net.max_lag
    Xu = input_regressors(u, L, nb, nk, 0)
    oe = OutputErrorProblem(Xu, y[L:], y[L - na : L], na, hidden, newton=newton)
    theta = np.random.default_rng(seed + 1).uniform(-0.7, 0.7, size=net.n_params)
    return oe, theta


@pytest.mark.parametrize(
    "na, nb, nk",
    [(2, [2], [1]), (1, [1, 1], [0, 2]), (3, [1], [1]), (0, [2, 1], [0, 1])],
)
def test_sensitivities_match_finite_differences(na, nb, nk):
    oe, theta = _oe_problem(na, nb, nk, hidden=4, newton=False)
    _, yhat = oe.residuals(theta)
    J = oe.jacobian(theta, yhat)
    eps = 1e-6
    J_fd = np.empty_like(J)
    for i in range(theta.size):
        d = np.zeros_like(theta)
        d[i] = eps
        J_fd[:, i] = (oe.simulate(theta + d) - oe.simulate(theta - d)) / (2 * eps)
    assert np.max(np.abs(J - J_fd)) <= 1e-6 * max(1.0, np.max(np.abs(J_fd)))


def test_newton_trajectory_equals_the_recursion():
    oe, theta = _oe_problem(2, [2], [1], hidden=5, n=500)
    sequential, _ = _oe_problem(2, [2], [1], hidden=5, n=500, newton=False)
    _, yhat = oe.residuals(theta)
    oe.jacobian(theta, yhat)  # sets the reference point
    step = 0.01 * np.random.default_rng(3).normal(size=theta.size)
    y_newton = oe.simulate(theta + step)
    assert oe.stats["newton"] == 1 and oe.stats["sequential"] == 1  # the reference run
    y_seq = sequential.simulate(theta + step)
    assert sequential.stats["newton"] == 0
    np.testing.assert_allclose(y_newton, y_seq, atol=1e-10)


def test_recovers_a_known_network_to_noise_level(first_order_data):
    u, y, true_net, noise = first_order_data
    m = NNOE(na=1, nb=[1], nk=[1], hidden=3, seed=0, restarts=2).fit(u, y, max_iter=150)
    assert m.mse_ < 1.3 * noise**2
    u_val = aprbs_like(600, seed=9)
    y_true = true_net.simulate(u_val, [0.0])
    y_sim = m.simulate(u_val, y_true[:1])
    assert np.sqrt(np.mean((y_sim - y_true) ** 2)) < 3 * noise
    assert m.fpe > m.mse_  # FPE = MSE (N + p) / (N - p)
    assert m.fpe == pytest.approx(
        m.mse_ * (m.n_samples_ + m.n_params) / (m.n_samples_ - m.n_params)
    )
    assert m.history_[-1] <= m.history_[0]


def test_fit_is_deterministic_for_a_seed(first_order_data):
    u, y, _, _ = first_order_data
    a = NNOE(1, [1], [1], 3, seed=4, restarts=1).fit(u, y, max_iter=20)
    b = NNOE(1, [1], [1], 3, seed=4, restarts=1).fit(u, y, max_iter=20)
    np.testing.assert_array_equal(a.theta_, b.theta_)


def test_static_network_with_direct_feedthrough():
    rng = np.random.default_rng(0)
    u = rng.uniform(-1, 1, size=(400, 2))
    y = np.tanh(1.5 * u[:, 0]) * u[:, 1] + 0.01 * rng.normal(size=400)
    m = NNOE(na=0, nb=[1, 1], nk=[0, 0], hidden=6, restarts=2).fit(u, y, max_iter=200)
    assert m.max_lag == 0
    assert m.mse_ < 4 * 0.01**2
    y_sim = m.simulate(u)
    assert y_sim.shape == (400,)


def test_predict_step_and_gradient_are_consistent_with_simulate(first_order_data):
    u, y, _, _ = first_order_data
    m = NNOE(2, [2], [1], 4, restarts=1).fit(u, y, max_iter=10)
    y_sim = m.simulate(u, y[: m.max_lag])
    t = 50
    phi = m.regressor([y_sim[t - 1], y_sim[t - 2]], [u[t::-1, 0]])
    np.testing.assert_allclose(phi, [y_sim[t - 1], y_sim[t - 2], u[t - 1, 0], u[t - 2, 0]])
    assert m.predict_step(phi) == pytest.approx(y_sim[t], abs=1e-10)
    g = m.regressor_gradient(phi)
    eps = 1e-6
    g_fd = [
        (m.predict_step(phi + e) - m.predict_step(phi - e)) / (2 * eps) for e in np.eye(4) * eps
    ]
    np.testing.assert_allclose(g, g_fd, rtol=1e-5, atol=1e-8)
    assert m.n_regressors == 4
    assert m.n_params == 4 * 5 + 5
    assert m.regressor_names("speed", ["pump_position"]) == [
        "speed(k-1)",
        "speed(k-2)",
        "pump_position(k-1)",
        "pump_position(k-2)",
    ]


def test_simulate_accepts_na_initial_outputs(first_order_data):
    u, y, _, _ = first_order_data
    m = NNOE(1, [2], [2], 3, restarts=1).fit(u, y, max_iter=5)
    assert m.max_lag == 3
    short = m.simulate(u, y[: m.na])
    full = m.simulate(u, y[: m.max_lag])
    assert short.shape == full.shape == y.shape
    assert np.all(np.isfinite(short))
    np.testing.assert_allclose(short[200:], full[200:], atol=1e-6)  # the start is forgotten


@pytest.mark.parametrize(
    "u, y, match",
    [
        (np.full((100, 1), np.nan), np.zeros(100), "NaN"),
        (np.zeros((100, 2)), np.zeros(100), "shape"),
        (np.zeros((100, 1)), np.zeros(90), "shape"),
        (np.zeros((100, 1)), np.r_[np.zeros(99), np.inf], "NaN or infinite"),
        (np.zeros((10, 1)), np.zeros(10), "too little data"),
    ],
)
def test_bad_data_is_refused(u, y, match):
    with pytest.raises(IdentificationError, match=match):
        NNOE(1, [1], [1], 3).fit(u, y)


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(na=-1),
        dict(nb=[1, 1]),
        dict(nb=[0], na=0),
        dict(hidden=0),
        dict(nk=[-1]),
        dict(restarts=0),
        dict(weight_decay=-1.0),
        dict(init="bogus"),
        dict(screen_iter=-1),
        dict(screen_iter=2.5),
        dict(screen_iter=True),
    ],
)
def test_bad_structures_are_refused_by_fit_not_by_the_constructor(kwargs):
    """scikit-learn's rule: the constructor stores, ``fit`` (and ``set_weights``) check."""
    args = dict(na=1, nb=[1], nk=[1], hidden=3) | kwargs
    model = NNOE(**args)
    assert model.get_params() | args == model.get_params()  # stored as given
    u = np.random.default_rng(0).uniform(-1, 1, (200, 1))
    with pytest.raises(IdentificationError):
        model.fit(u, np.tanh(np.cumsum(u[:, 0]) * 0.1), max_iter=2)
    with pytest.raises(IdentificationError):
        model.set_weights(np.zeros(13), {})


def test_unfitted_model_says_so():
    m = NNOE(1, [1], [1], 3)
    with pytest.raises(NotFittedError):
        m.simulate(np.zeros((10, 1)), [0.0])
    with pytest.raises(NotFittedError):
        _ = m.fpe
    with pytest.raises(IdentificationError, match="initial outputs"):
        known_nnoe(na=2).simulate(np.zeros((10, 1)), [0.0])
