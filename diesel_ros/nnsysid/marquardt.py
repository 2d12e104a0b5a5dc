"""Batch Levenberg-Marquardt with Marquardt's damping schedule (NNSYSID's ``marq``).

The criterion, as in Nørgaard et al. (2000), is

    W(theta) = 1/(2M) [ e(theta)' e(theta) + theta' D theta ],   e = y - yhat(theta),

with D a diagonal weight-decay matrix. Each iteration solves

    (R + lambda I) h = G,   R = (J'J + D)/M,   G = (J'e - D theta)/M,   J = d yhat/d theta,

and compares the actual decrease with the one the local quadratic model predicts,

    L(0) - L(h) = 1/2 (h'G + lambda h'h),

to move lambda (Marquardt 1963; Fletcher's ratio test): ratio > 0.75 halves it, ratio < 0.25
doubles it; the step is kept only if W decreased. One iteration is one trial step, i.e. one
evaluation of the criterion, accepted or not (so ``max_iter`` bounds the work). Each trial
factorises the small p x p system by Cholesky (an eigendecomposition of R, once per
accepted point, where that fails).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from .blas import on_one_blas_thread, one_blas_thread


class LeastSquaresProblem(Protocol):
    """A model whose prediction error we minimise; NARX and OE fits both implement it."""

    def residuals(self, theta: np.ndarray) -> tuple[np.ndarray, Any]:
        """Return ``e = y - yhat(theta)`` and whatever :meth:`jacobian` needs to reuse."""
        ...

    def jacobian(self, theta: np.ndarray, cache: Any) -> np.ndarray:
        """Return ``J = d yhat / d theta`` (M x p) at ``theta`` (``cache`` from residuals)."""
        ...


@dataclass
class MarquardtResult:
    """What :func:`marquardt` found, with enough state to compute the FPE afterwards."""

    theta: np.ndarray
    criterion: float  #: W(theta), weight-decay term included
    sse: float  #: e'e at theta
    residuals: np.ndarray
    jacobian: np.ndarray  #: J at theta (d yhat / d theta)
    n_iter: int  #: trial steps taken (criterion evaluations after the first)
    n_accepted: int
    stop_reason: str
    history: list[float] = field(default_factory=list)  #: W after each accepted step


@dataclass
class _Point:
    """theta with its residuals, the reusable cache and the criterion W(theta)."""

    theta: np.ndarray
    e: np.ndarray
    cache: Any
    sse: float
    crit: float


def _evaluate(problem: LeastSquaresProblem, theta: np.ndarray, D: np.ndarray) -> _Point:
    """One criterion evaluation: W(theta) = 1/(2M) [e'e + theta' D theta]."""
    e, cache = problem.residuals(theta)
    sse = float(e @ e)
    crit = 0.5 * (sse + float(theta @ (D * theta))) / e.size
    return _Point(theta, e, cache, sse, crit)


class _Step:
    """The damped Gauss-Newton system at an accepted point.

    R = (J'J + D)/M and G = (J'e - D theta)/M. Each trial solves (R + lambda I) h = G by
    Cholesky (LAPACK's dpotrf/dpotrs: about 17 us for NNSYSID's 26 x 26, where the
    eigendecomposition this replaced took 150 us, a quarter of a whole LM step); where
    R + lambda I is not positive definite to working precision (a tiny lambda on a
    rank-deficient J), R is diagonalised once, R = Q diag(S) Q', and h = Q (Q'G / (S +
    lambda)), as before.
    """

    def __init__(self, J: np.ndarray, point: _Point, D: np.ndarray) -> None:
        M = point.e.size
        self.R = (J.T @ J + np.diag(D)) / M  # eq. R = (J'J + D)/M
        self.G = (J.T @ point.e - D * point.theta) / M  # eq. G = (J'e - D theta)/M
        self._eig: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def solve(self, lam: float) -> tuple[np.ndarray, float]:
        """Solve (R + lambda I) h = G; returns h and the predicted decrease L(0) - L(h)."""
        h = self._cholesky(lam) if self._eig is None else None
        if h is None:
            if self._eig is None:  # not positive definite: diagonalise R, once
                S, Q = np.linalg.eigh(self.R)
                self._eig = (S, Q, Q.T @ self.G)
            S, Q, QG = self._eig
            h = Q @ (QG / (S + lam))  # (R + lambda I) h = G
        predicted = 0.5 * (float(h @ self.G) + lam * float(h @ h))  # L(0) - L(h)
        return h, predicted

    def _cholesky(self, lam: float) -> np.ndarray | None:
        """The step by Cholesky of R + lambda I; None where it is not positive definite."""
        from scipy.linalg.lapack import dpotrf, dpotrs  # here: scipy's import, as problems

        A = self.R + lam * np.eye(self.R.shape[0])
        factor, info = dpotrf(A, lower=1, clean=0, overwrite_a=1)
        if info != 0:
            return None
        h, info = dpotrs(factor, self.G, lower=1)
        if info != 0 or not np.all(np.isfinite(h)):
            return None
        step: np.ndarray = h
        return step


def _gain_ratio(crit: float, crit_new: float, predicted: float) -> float:
    """Actual over predicted decrease of W; -inf for a non-finite or useless trial."""
    if not np.isfinite(crit_new):
        return -np.inf
    return (crit - crit_new) / predicted if predicted > 0 else -np.inf


def _damping(lam: float, ratio: float) -> float:
    """Marquardt's schedule: ratio > 0.75 halves lambda, ratio < 0.25 doubles it."""
    if ratio > 0.75:
        return lam * 0.5
    if ratio < 0.25:
        return lam * 2.0
    return lam


@on_one_blas_thread
def marquardt(
    problem: LeastSquaresProblem,
    theta0: np.ndarray,
    *,
    max_iter: int = 200,
    decay: np.ndarray | float = 0.0,
    lambda0: float = 1.0,
    lambda_max: float = 1e8,
    grad_tol: float = 1e-7,
    crit_tol: float = 0.0,
    rel_tol: float = 1e-7,
    patience: int = 5,
) -> MarquardtResult:
    """Minimise ``W(theta)`` from ``theta0`` with Levenberg-Marquardt.

    Args:
        problem: residuals and Jacobian of the model.
        theta0: starting parameters (not modified).
        max_iter: bound on trial steps.
        decay: weight decay, a scalar (alpha, D = alpha I) or one value per parameter.
        lambda0: initial damping, in units of the normalised Hessian R.
        lambda_max: stop when the damping needed to make progress exceeds this.
        grad_tol: stop when ``max |G|`` falls below it (a stationary point).
        crit_tol: stop when W falls below it (NNSYSID's ``stop_crit``).
        rel_tol: stop after ``patience`` consecutive accepted steps each decreasing W by
            less than ``rel_tol * W`` (the fit has converged for practical purposes).
        patience: see ``rel_tol``.

    Returns:
        The last accepted point, its Jacobian, the work done and why it stopped.

    Raises:
        FloatingPointError: W is not finite at ``theta0``.
    """
    run = Marquardt(problem, theta0, decay=decay, lambda0=lambda0, lambda_max=lambda_max,
                    grad_tol=grad_tol, crit_tol=crit_tol, rel_tol=rel_tol, patience=patience)
    return run.run(max_iter)


class Marquardt:
    """One Levenberg-Marquardt minimisation that can stop at a budget and go on later.

    ``run(k)`` iterates until ``k`` trial steps have been taken in all (or another stop
    test ends the minimisation for good); a later ``run(m)`` with ``m > k`` continues
    from the very state it stopped in (point, damping, patience count, diagonalised
    system), so ``run(k)`` then ``run(m)`` gives the same bits as ``run(m)`` alone. That
    is what lets :class:`~.nnoe.NNOE` screen several starts for a few steps and finish
    only the best one. :func:`marquardt` is ``Marquardt(...).run(max_iter)``; the
    arguments are its own. The problem must not be used by another minimisation in
    between (an output-error problem remembers its last accepted point: give each
    minimisation its own ``fork()``).

    Raises:
        FloatingPointError: W is not finite at ``theta0``.
    """

    def __init__(
        self,
        problem: LeastSquaresProblem,
        theta0: np.ndarray,
        *,
        decay: np.ndarray | float = 0.0,
        lambda0: float = 1.0,
        lambda_max: float = 1e8,
        grad_tol: float = 1e-7,
        crit_tol: float = 0.0,
        rel_tol: float = 1e-7,
        patience: int = 5,
    ) -> None:
        self.problem = problem
        self._tests = (float(lambda_max), float(grad_tol), float(crit_tol), float(rel_tol),
                       int(patience))
        theta = np.array(theta0, dtype=float)
        self._D = np.broadcast_to(np.asarray(decay, dtype=float), (theta.size,)).copy()
        with one_blas_thread():
            self._point = _evaluate(problem, theta, self._D)
            if not np.isfinite(self._point.crit):
                raise FloatingPointError("criterion is not finite at the starting point")
            self._J = problem.jacobian(self._point.theta, self._point.cache)
        self._lam = float(lambda0)
        self._history = [self._point.crit]
        self._n_iter = self._n_accepted = self._slow = 0
        self._step: _Step | None = None
        self._stop = ""  # why it stopped last; final unless "max_iter"

    @property
    def criterion(self) -> float:
        """W at the current (last accepted) point."""
        return self._point.crit

    @property
    def theta(self) -> np.ndarray:
        """The current (last accepted) point."""
        return self._point.theta

    @property
    def finished(self) -> bool:
        """True when a test other than the trial budget ended it: more budget does nothing."""
        return self._stop not in ("", "max_iter")

    @on_one_blas_thread
    def run(self, max_iter: int) -> MarquardtResult:
        """Iterate until ``max_iter`` trial steps in all, or another stop; the result so far."""
        lambda_max, grad_tol, crit_tol, rel_tol, patience = self._tests
        problem, D = self.problem, self._D
        point, J, lam, step = self._point, self._J, self._lam, self._step
        n_iter, n_accepted, slow = self._n_iter, self._n_accepted, self._slow
        history = self._history
        stop = self._stop
        while not self.finished:  # (self._stop is only written after the loop)
            if step is None:
                step = _Step(J, point, D)
                if float(np.max(np.abs(step.G))) < grad_tol:
                    stop = "gradient"
                    break
            stop = _limit_reached(point.crit <= crit_tol, n_iter >= max_iter, lam > lambda_max)
            if stop:
                break
            n_iter += 1
            h, predicted = step.solve(lam)
            trial = _evaluate(problem, point.theta + h, D)
            lam = _damping(lam, _gain_ratio(point.crit, trial.crit, predicted))
            if np.isfinite(trial.crit) and trial.crit < point.crit:  # accept the step
                slow = slow + 1 if point.crit - trial.crit < rel_tol * point.crit else 0
                point, step = trial, None
                J = problem.jacobian(point.theta, point.cache)
                n_accepted += 1
                history.append(point.crit)
                if slow >= patience:
                    stop = "relative_decrease"
                    break
        self._point, self._J, self._lam, self._step = point, J, lam, step
        self._n_iter, self._n_accepted, self._slow, self._stop = n_iter, n_accepted, slow, stop
        return MarquardtResult(
            theta=point.theta,
            criterion=point.crit,
            sse=point.sse,
            residuals=point.e,
            jacobian=J,
            n_iter=n_iter,
            n_accepted=n_accepted,
            stop_reason=stop,
            history=list(history),
        )


def _limit_reached(criterion: bool, iterations: bool, damping: bool) -> str:
    """The stop reason of the first limit reached, in the order they are tested; or ""."""
    if criterion:
        return "criterion"
    if iterations:
        return "max_iter"
    return "damping" if damping else ""
