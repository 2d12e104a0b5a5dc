"""The least-squares problems Levenberg-Marquardt solves for an NNOE, and their gradients.

Two problems share one network and one data set (normalised units):

* :class:`NarxProblem`, one step ahead: the regressor holds *measured* past outputs, so
  the network is a static map and its Jacobian is dF/dtheta row by row;
* :class:`OutputErrorProblem`, simulation: the regressor holds the model's own past
  outputs, so each output depends on theta also through all earlier ones, and the
  Jacobian is the forward sensitivity of :func:`nnoe_sensitivities`.

The per-sample recursion is the only sequential code (:mod:`._kernels`), compiled by
numba in a fit. Without numba (or with ``DIESEL_ROS_JIT=0``), near an accepted LM point
the trajectory is obtained instead by Newton's method on the whole record
(:func:`newton_trajectory`), which uses the same banded matrix as the gradient.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from typing import Any

import numpy as np

from . import mlp
from ._kernels import compiled_recursion, compiled_sensitivities, simulate_recursion


def nnoe_sensitivities(dF_dtheta_t: np.ndarray, dF_dy: np.ndarray) -> np.ndarray:
    """Output-error gradient ``psi(t) = d yhat(t) / d theta`` through the recursion.

    The forward sensitivity equation (Nørgaard et al. 2000, sec. 3.3, the OE gradient),

        psi(t) = dF/dtheta(t) + sum_{k=1..na} dF/dyhat(t-k)(t) psi(t-k),

    with psi = 0 for the fixed initial outputs, is a lower-triangular banded linear system
    ``(I - A) Psi = dF/dtheta`` with A holding dF/dyhat(t-k)(t) on its k-th sub-diagonal.
    It is solved for all p columns at once by LAPACK's banded triangular solver, which
    runs the same recursion in compiled code (about 15x faster than a per-sample loop).

    Args:
        dF_dtheta_t: (p x M) partial derivatives of F w.r.t. theta, one column per sample.
        dF_dy: (M x na) partial derivatives of F w.r.t. its past-output regressors.

    Returns:
        (M x p) Fortran-ordered matrix ``Psi`` (row t is psi(t)').
    """
    M, na = dF_dy.shape
    if na == 0:
        return dF_dtheta_t.T
    band = np.zeros((na + 1, M))
    band[0] = 1.0
    for k in range(1, na + 1):
        band[k, : M - k] = -dF_dy[k:, k - 1]  # entry (t, t-k) of I - A
    psi: np.ndarray
    info: int
    from scipy.linalg.lapack import dtbtrs  # here: 0.4 s of import a node does not need

    psi, info = dtbtrs(band, dF_dtheta_t.T, uplo="L", diag="U", overwrite_b=1)
    if info != 0:  # unit diagonal: cannot be singular; guard against misuse
        raise FloatingPointError(f"dtbtrs failed with info={info}")
    return psi


def max_lag(na: int, nb: Sequence[int], nk: Sequence[int]) -> int:
    """Samples of history phi(t) needs: ``max(na, nk_i + nb_i - 1)``."""
    lags = [k + b - 1 for b, k in zip(nb, nk, strict=True) if b > 0]
    return max([na, *lags])


def input_regressors(
    u: np.ndarray, t_start: int, nb: Sequence[int], nk: Sequence[int], pad: int
) -> np.ndarray:
    """Input part of phi(t) for t = t_start .. N-1; u before sample 0 is held at u[0].

    Holding the first sample means "the system rested before the record", which only
    matters when :meth:`NNOE.simulate` is started with fewer than ``max_lag`` outputs.
    """
    N = u.shape[0]
    upad = np.concatenate([np.repeat(u[:1], pad, axis=0), u]) if pad else u
    cols = []
    for i, (b, k) in enumerate(zip(nb, nk, strict=True)):
        for j in range(b):
            start = t_start + pad - k - j
            cols.append(upad[start : start + N - t_start, i])
    if not cols:
        return np.empty((N - t_start, 0))
    return np.column_stack(cols)


def output_lags(y_full: np.ndarray, t_start: int, na: int) -> np.ndarray:
    """Columns y(t-1) .. y(t-na) for t = t_start .. len(y_full)-1."""
    N = y_full.shape[0]
    if na == 0:
        return np.empty((N - t_start, 0))
    return np.column_stack([y_full[t_start - k : N - k] for k in range(1, na + 1)])


class NarxProblem:
    """One-step-ahead fit: measured outputs in the regressor, so F is a static map.

    Args:
        X: (M x n) regressors, measured outputs included.
        target: (M,) outputs to predict.
        hidden: tanh units of the network.
    """

    def __init__(self, X: np.ndarray, target: np.ndarray, hidden: int) -> None:
        self.X, self.target, self.hidden = X, target, hidden

    def residuals(self, theta: np.ndarray) -> tuple[np.ndarray, Any]:
        """One-step prediction errors; the hidden activations are the Jacobian's cache."""
        yhat, Hh = mlp.forward(theta, self.X, self.hidden)
        return self.target - yhat, Hh

    def jacobian(self, theta: np.ndarray, cache: Any) -> np.ndarray:
        """dF/dtheta row by row: the regressor does not depend on theta."""
        return mlp.param_gradient_t(theta, self.X, cache).T


class OutputErrorProblem:
    """Simulation-error fit: the regressor holds the model's own past outputs.

    Trial points of LM lie close to the last accepted one, whose trajectory and
    sensitivities are known; there the trajectory is found by Newton's method instead of
    the sample-by-sample recursion (see :meth:`simulate`).

    Args:
        Xu: (M x sum(nb)) input part of the regressors.
        target: (M,) outputs to simulate.
        y_init: the na outputs before the first residual, oldest first.
        na: past outputs in the regressor.
        hidden: tanh units of the network.
        newton: solve trial trajectories by Newton's method near the last accepted
            point (False: always the recursion).
        compiled: run the recursion compiled (:func:`._kernels.compiled_recursion`)
            wherever numba is at hand, and then never Newton's method: the compiled
            loop is several times faster than a Newton solve and gives the recursion's
            own bits. What a fit uses (:func:`.segments.training_problems`); the
            default, False, imports no numba (:meth:`NNOE.simulate`).
    """

    def __init__(
        self,
        Xu: np.ndarray,
        target: np.ndarray,
        y_init: np.ndarray,
        na: int,
        hidden: int,
        newton: bool = True,
        compiled: bool = False,
    ) -> None:
        self.Xu, self.target, self.na, self.hidden = Xu, target, na, hidden
        self.y_init = y_init  # the na outputs before the first residual, oldest first
        self.n_inputs = na + Xu.shape[1]
        self.newton = newton and na > 0
        self.compiled = compiled
        self._ref: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        # the last compiled simulation: its trajectory and hidden units (the Jacobian's)
        self._hidden: tuple[np.ndarray, np.ndarray] | None = None
        self.stats = {"newton": 0, "sequential": 0, "sweeps": 0, "compiled": 0}

    def forget_reference(self) -> None:
        """Drop the last accepted point (a new start is not near it)."""
        self._ref = None

    def fork(self) -> OutputErrorProblem:
        """The same problem (data shared, not copied) with no last accepted point.

        For minimisations that alternate (the screened starts of a fit): each remembers
        its own reference trajectory, so each goes on exactly as if it ran alone.
        """
        twin = copy.copy(self)
        twin._ref = twin._hidden = None
        return twin

    def _input_part(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        W1, w2 = mlp.unpack(theta, self.n_inputs, self.hidden)
        C = self.Xu @ W1[:, self.na : -1].T + W1[:, -1]
        return C, W1[:, : self.na], w2

    def simulate(self, theta: np.ndarray) -> np.ndarray:
        """Normalised OE simulation.

        Compiled where it can be, else Newton from the predicted trajectory, else the
        recursion in Python.
        """
        C, Wy, w2 = self._input_part(theta)
        if self.na == 0:
            y_static: np.ndarray = np.tanh(C) @ w2[:-1] + w2[-1]
            return y_static
        recursion = compiled_recursion() if self.compiled else None
        if recursion is not None:
            self.stats["compiled"] += 1
            hidden = np.empty(C.shape)
            y_c = recursion(C, Wy, w2[:-1], float(w2[-1]), self.y_init[::-1], hidden)
            self._hidden = (y_c, hidden)  # for the Jacobian, if this point is accepted
            return y_c
        if self.newton and self._ref is not None:
            theta_ref, y_ref, psi_ref = self._ref
            y, sweeps = newton_trajectory(
                C, Wy, w2, self.y_init, y_ref + psi_ref @ (theta - theta_ref)
            )
            self.stats["sweeps"] += sweeps
            if y is not None:
                self.stats["newton"] += 1
                return y
        self.stats["sequential"] += 1
        return simulate_recursion(C, Wy, w2[:-1], float(w2[-1]), self.y_init[::-1])

    def regressors(self, yhat: np.ndarray) -> np.ndarray:
        """phi(t) of every residual sample, the past outputs taken from ``yhat``."""
        y_full = np.concatenate([self.y_init, yhat])
        return np.hstack([output_lags(y_full, self.na, self.na), self.Xu])

    def residuals(self, theta: np.ndarray) -> tuple[np.ndarray, Any]:
        """Simulation errors; the simulated trajectory is the Jacobian's cache."""
        yhat = self.simulate(theta)
        return self.target - yhat, yhat

    def jacobian(self, theta: np.ndarray, cache: Any) -> np.ndarray:
        """The forward sensitivities through the recursion (:func:`nnoe_sensitivities`).

        The point becomes the reference the next trial trajectories start from.
        """
        sensitivities = compiled_sensitivities() if self.compiled and self.na > 0 else None
        if sensitivities is not None:
            W1, w2 = mlp.unpack(theta, self.n_inputs, self.hidden)
            if self._hidden is None or self._hidden[0] is not cache:  # not the last trial's
                self.simulate(theta)
            assert self._hidden is not None
            psi_c = sensitivities(self.Xu, self.y_init, cache, self._hidden[1], W1, w2)
            self._ref = (theta.copy(), cache, psi_c)
            return psi_c
        X = self.regressors(cache)
        Hh = mlp.hidden_activations(theta, X, self.hidden)
        G = mlp.param_gradient_t(theta, X, Hh)
        dF_dy = mlp.input_gradient(theta, Hh, self.n_inputs)[:, : self.na]
        psi = nnoe_sensitivities(G, dF_dy)
        self._ref = (theta.copy(), cache, psi)
        return psi


def compile_kernels() -> bool:
    """Compile the fit's loops into numba's on-disk cache (or load them); False without.

    ``make install`` runs it (through :mod:`diesel_ros.control.kernels_warm`), so the
    first fit after an install loads the machine code instead of compiling it (about
    2 s of CPU). Every signature a fit calls is the one of this small problem: float64
    arrays, whatever the structure.
    """
    if compiled_recursion() is None or compiled_sensitivities() is None:
        return False
    oe = OutputErrorProblem(np.zeros((8, 1)), np.zeros(8), np.zeros(2), 2, 2, compiled=True)
    theta = np.full(mlp.n_params(3, 2), 0.1)
    _, yhat = oe.residuals(theta)
    oe.jacobian(theta, yhat)
    return True


def newton_trajectory(
    C: np.ndarray,
    Wy: np.ndarray,
    w2: np.ndarray,
    y_init: np.ndarray,
    guess: np.ndarray,
    tol: float = 1e-9,
    max_sweeps: int = 8,
) -> tuple[np.ndarray | None, int]:
    """Solve the whole OE trajectory ``y = F(S y)`` by Newton's method, or give up (None).

    With g(y) = y - F(y(t-1) .. y(t-na), u), dg/dy = I - A is the same banded
    lower-triangular matrix as in :func:`nnoe_sensitivities`, so each Newton step

        y <- y - (I - A)^-1 g(y)

    costs one vectorised network evaluation and one banded solve, against one Python
    iteration per sample for the recursion. Started from the linearised prediction
    ``y_ref + Psi (theta - theta_ref)`` it converges quadratically; the last correction
    is below ``tol`` (normalised units), so the error left is of order tol^2. Returns the
    trajectory, or None (the caller falls back to the recursion) if it has not converged
    in ``max_sweeps``, and the number of sweeps made.
    """
    na = Wy.shape[1]
    M = C.shape[0]
    y = np.array(guess, dtype=float)
    band = np.zeros((na + 1, M))
    band[0] = 1.0
    from scipy.linalg.lapack import dtbtrs  # here: 0.4 s of import a node does not need

    for sweep in range(1, max_sweeps + 1):
        y_full = np.concatenate([y_init, y])
        lags = output_lags(y_full, na, na)
        Hh = np.tanh(C + lags @ Wy.T)
        g = y - (Hh @ w2[:-1] + w2[-1])
        dF_dy = ((1.0 - Hh * Hh) * w2[:-1]) @ Wy
        for k in range(1, na + 1):
            band[k, : M - k] = -dF_dy[k:, k - 1]
        step, info = dtbtrs(band, g[:, None], uplo="L", diag="U")
        if info != 0 or not np.all(np.isfinite(step)):
            return None, sweep
        y -= step[:, 0]
        if float(np.max(np.abs(step))) <= tol:
            return y, sweep
    return None, max_sweeps
