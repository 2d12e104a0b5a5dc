"""Batch Levenberg-Marquardt with Marquardt's damping schedule (NNSYSID's ``marq``).

The criterion, as in Nørgaard et al. (2000), is

    W(theta) = 1/(2M) [ e(theta)' e(theta) + theta' D theta ],   e = y - yhat(theta),

with D a diagonal weight-decay matrix. Each iteration solves

    (R + lambda I) h = G,   R = (J'J + D)/M,   G = (J'e - D theta)/M,   J = d yhat/d theta,

and compares the actual decrease with the one the local quadratic model predicts,

    L(0) - L(h) = 1/2 (h'G + lambda h'h),

to move lambda (Marquardt 1963; Fletcher's ratio test): ratio > 0.75 halves it, ratio < 0.25
doubles it; the step is kept only if W decreased. One iteration is one trial step, i.e. one
evaluation of the criterion, accepted or not (so ``max_iter`` bounds the work). R is
diagonalised once per accepted step, so a rejected trial costs a simulation and no
factorisation.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np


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
    """
    theta = np.array(theta0, dtype=float)
    p = theta.size
    D = np.broadcast_to(np.asarray(decay, dtype=float), (p,)).copy()
    e, cache = problem.residuals(theta)
    M = e.size
    sse = float(e @ e)
    crit = 0.5 * (sse + float(theta @ (D * theta))) / M
    if not np.isfinite(crit):
        raise FloatingPointError("criterion is not finite at the starting point")
    J = problem.jacobian(theta, cache)
    lam = float(lambda0)
    history = [crit]
    n_iter = n_accepted = slow = 0
    stop = "max_iter"
    need_factor = True
    while True:
        if need_factor:
            R = (J.T @ J + np.diag(D)) / M  # eq. R = (J'J + D)/M
            G = (J.T @ e - D * theta) / M  # eq. G = (J'e - D theta)/M
            if float(np.max(np.abs(G))) < grad_tol:
                stop = "gradient"
                break
            S, Q = np.linalg.eigh(R)
            QG = Q.T @ G
            need_factor = False
        if crit <= crit_tol:
            stop = "criterion"
            break
        if n_iter >= max_iter:
            break
        if lam > lambda_max:
            stop = "damping"
            break
        n_iter += 1
        h = Q @ (QG / (S + lam))  # (R + lambda I) h = G
        predicted = 0.5 * (float(h @ G) + lam * float(h @ h))  # L(0) - L(h)
        theta_new = theta + h
        e_new, cache_new = problem.residuals(theta_new)
        sse_new = float(e_new @ e_new)
        crit_new = 0.5 * (sse_new + float(theta_new @ (D * theta_new))) / M
        if not np.isfinite(crit_new):
            ratio = -np.inf
        else:
            ratio = (crit - crit_new) / predicted if predicted > 0 else -np.inf
        if ratio > 0.75:
            lam *= 0.5
        elif ratio < 0.25:
            lam *= 2.0
        if np.isfinite(crit_new) and crit_new < crit:
            slow = slow + 1 if crit - crit_new < rel_tol * crit else 0
            theta, e, cache, sse, crit = theta_new, e_new, cache_new, sse_new, crit_new
            J = problem.jacobian(theta, cache)
            need_factor = True
            n_accepted += 1
            history.append(crit)
            if slow >= patience:
                stop = "relative_decrease"
                break
    return MarquardtResult(
        theta=theta,
        criterion=crit,
        sse=sse,
        residuals=e,
        jacobian=J,
        n_iter=n_iter,
        n_accepted=n_accepted,
        stop_reason=stop,
        history=history,
    )
