"""Screened restarts: every start gets a few OE steps, only the best goes on, exactly."""

from __future__ import annotations

import numpy as np
import pytest
from ident_synthetic import aprbs_like

from diesel_ros.identification import NNOE, IdentificationError
from diesel_ros.nnsysid import mlp
from diesel_ros.nnsysid._kernels import compiled_recursion, simulate_recursion
from diesel_ros.nnsysid.marquardt import Marquardt, marquardt


def _data(n: int = 400, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A second-order nonlinear system with several local minima for a small network."""
    u = aprbs_like(n, seed=seed)
    y = np.zeros(n)
    for t in range(2, n):
        y[t] = 0.6 * y[t - 1] - 0.2 * y[t - 2] + np.tanh(1.5 * u[t - 1, 0]) + 0.2 * y[t - 1] ** 2
        y[t] = np.clip(y[t], -5.0, 5.0)
    return u, y + 0.02 * np.random.default_rng(seed + 1).normal(size=n)


def test_screening_keeps_the_best_start_and_finishes_it_as_its_full_run() -> None:
    u, y = _data()
    full = NNOE(2, [2], [1], 4, seed=1, restarts=4, screen_iter=0).fit(u, y, max_iter=40)
    screened = NNOE(2, [2], [1], 4, seed=1, restarts=4, screen_iter=5).fit(u, y, max_iter=40)
    runs = screened.restarts_
    kept = [r for r in runs if r["stop"] != "screened_out"]
    assert len(kept) == 1 and len(runs) == 4
    dropped = [r for r in runs if r["stop"] == "screened_out"]
    assert all(r["oe_iter"] == 5 and r["criterion"] == r["screen_criterion"] for r in dropped)
    best = min(runs, key=lambda r: r["screen_criterion"])
    assert kept[0]["restart"] == best["restart"]  # the lowest criterion after screening
    # the kept start went on from where it stopped: the same bits as that start run alone
    alone = full.restarts_[best["restart"]]
    assert screened.mse_ == alone["mse"] and screened.criterion_ == alone["criterion"]
    assert screened.n_iter_ == alone["oe_iter"] and kept[0]["oe_iter"] == alone["oe_iter"]


def test_without_screening_every_start_runs_and_the_lowest_criterion_wins() -> None:
    u, y = _data(seed=2)
    m = NNOE(2, [2], [1], 4, seed=3, restarts=3, screen_iter=0).fit(u, y, max_iter=30)
    assert all("screen_criterion" not in r and r["stop"] != "screened_out"
               for r in m.restarts_)
    assert m.criterion_ == min(r["criterion"] for r in m.restarts_)


def test_one_restart_is_never_screened_and_is_the_narx_start_then_lm() -> None:
    u, y = _data(seed=4)
    m = NNOE(2, [2], [1], 4, seed=5, restarts=1, screen_iter=3).fit(u, y, max_iter=30)
    assert m.n_iter_ > 3
    # the same fit from its public parts: random weights, the NARX start, then OE LM
    oe, narx, _ = m.training_problems(m.check_segments([(u, y)]))
    theta0 = mlp.init_params(np.random.default_rng([5, 0]), m.n_regressors, 4)
    theta0 = marquardt(narx, theta0, max_iter=m.narx_iter).theta
    direct = marquardt(oe.fork(), theta0, max_iter=30, rel_tol=m.rel_tol)
    np.testing.assert_array_equal(m.theta_, direct.theta)
    again = NNOE(2, [2], [1], 4, seed=5, restarts=1, screen_iter=0).fit(u, y, max_iter=30)
    np.testing.assert_array_equal(m.theta_, again.theta_)


def test_a_screen_as_long_as_the_fit_is_no_screening() -> None:
    u, y = _data(seed=6)
    a = NNOE(2, [2], [1], 3, restarts=2, screen_iter=25).fit(u, y, max_iter=20)
    b = NNOE(2, [2], [1], 3, restarts=2, screen_iter=0).fit(u, y, max_iter=20)
    np.testing.assert_array_equal(a.theta_, b.theta_)
    assert all(r["stop"] != "screened_out" for r in a.restarts_)


@pytest.mark.parametrize("bad", [-1, 2.5, True, "10", None])
def test_a_bad_screen_iter_is_refused_with_its_name(bad: object) -> None:
    u, y = _data(n=200)
    model = NNOE(2, [2], [1], 3, screen_iter=bad)  # type: ignore[arg-type]
    with pytest.raises(IdentificationError, match="screen_iter must be a non-negative integer"):
        model.fit(u, y, max_iter=5)
    with pytest.raises(IdentificationError, match="screen_iter"):
        NNOE(2, [2], [1], 3).set_params(screen_iter=bad).validate()


def test_screen_iter_is_a_parameter_and_part_of_the_stored_structure() -> None:
    m = NNOE(1, [1], [1], 3).set_params(screen_iter=4)
    assert m.get_params()["screen_iter"] == 4
    assert m.structure()["screen_iter"] == 4
    assert NNOE(1, [1], [1], 3).get_params()["screen_iter"] == 0  # off by default


class _Exponential:
    """yhat = a exp(b x), a small problem LM needs several steps for."""

    def __init__(self, x: np.ndarray, y: np.ndarray) -> None:
        self.x, self.y = x, y

    def residuals(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        yhat = theta[0] * np.exp(theta[1] * self.x)
        return self.y - yhat, yhat

    def jacobian(self, theta: np.ndarray, cache: object) -> np.ndarray:
        e = np.exp(theta[1] * self.x)
        return np.column_stack([e, theta[0] * self.x * e])


@pytest.mark.parametrize("first", [0, 1, 3, 7])
def test_marquardt_stopped_at_a_budget_goes_on_with_the_same_bits(first: int) -> None:
    x = np.linspace(0, 1, 50)
    problem = _Exponential(x, 2.0 * np.exp(-1.3 * x) + 0.01 * np.sin(40 * x))
    straight = marquardt(problem, np.array([5.0, 2.0]), max_iter=60)
    lm = Marquardt(problem, np.array([5.0, 2.0]))
    part = lm.run(first)
    assert part.n_iter == first and part.stop_reason == "max_iter"
    done = lm.run(60)
    np.testing.assert_array_equal(done.theta, straight.theta)
    assert done.history == straight.history
    assert (done.n_iter, done.n_accepted, done.stop_reason) == (
        straight.n_iter, straight.n_accepted, straight.stop_reason)


def test_marquardt_finished_by_a_stop_test_does_nothing_with_more_budget() -> None:
    x = np.linspace(0, 1, 50)
    problem = _Exponential(x, 2.0 * np.exp(-1.3 * x))
    lm = Marquardt(problem, np.array([1.0, 0.0]))
    first = lm.run(200)
    assert first.stop_reason != "max_iter" and lm.finished
    again = lm.run(400)
    np.testing.assert_array_equal(again.theta, first.theta)
    assert (again.n_iter, again.stop_reason) == (first.n_iter, first.stop_reason)


@pytest.mark.parametrize("na", [1, 2, 3])
def test_the_compiled_recursion_gives_the_recursions_bits(na: int) -> None:
    recursion = compiled_recursion()
    if recursion is None:
        pytest.skip("numba not at hand or DIESEL_ROS_JIT=0: fits use the recursion in Python")
    rng = np.random.default_rng(na)
    C = rng.normal(size=(500, 6))
    Wy = 0.4 * rng.normal(size=(6, na))
    w = 0.3 * rng.normal(size=6)
    y_init = rng.normal(size=na)
    np.testing.assert_array_equal(recursion(C, Wy, w, 0.1, y_init),
                                  simulate_recursion(C, Wy, w, 0.1, y_init))


def test_a_fit_simulates_compiled_where_numba_is_at_hand() -> None:
    if compiled_recursion() is None:
        pytest.skip("numba not at hand or DIESEL_ROS_JIT=0")
    u, y = _data(n=200)
    m = NNOE(2, [2], [1], 3)
    oe, _, _ = m.training_problems(m.check_segments([(u, y)]))
    lm = Marquardt(oe.fork(), np.zeros(m.n_params) + 0.1)
    lm.run(3)
    stats = lm.problem.stats  # type: ignore[attr-defined]
    assert stats["compiled"] >= 2 and stats["newton"] == 0 and stats["sequential"] == 0


class _TwinParameters:
    """yhat = (a + b) x: two parameters with one effect, so J'J is exactly singular."""

    def __init__(self, x: np.ndarray, y: np.ndarray) -> None:
        self.x, self.y = x, y

    def residuals(self, theta: np.ndarray) -> tuple[np.ndarray, None]:
        return self.y - (theta[0] + theta[1]) * self.x, None

    def jacobian(self, theta: np.ndarray, cache: object) -> np.ndarray:
        return np.column_stack([self.x, self.x])


@pytest.mark.parametrize("lambda0", [1.0, 1e-12, 1e-300])
def test_lm_steps_on_a_singular_system_stay_finite_and_reach_the_minimum(lambda0: float) -> None:
    """Where R + lambda I is singular to working precision (Cholesky fails), the step
    comes from the eigendecomposition instead: finite, and the fit still converges."""
    x = np.linspace(-1.0, 1.0, 40)
    r = marquardt(_TwinParameters(x, 3.0 * x), np.array([0.0, 0.0]), max_iter=60,
                  lambda0=lambda0)
    assert np.all(np.isfinite(r.theta))
    assert r.theta[0] + r.theta[1] == pytest.approx(3.0, rel=1e-6)
