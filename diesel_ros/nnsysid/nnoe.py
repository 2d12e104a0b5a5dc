"""NNOE: a neural Multi-Input Single-Output Output-Error model (NNSYSID's ``nnoe``).

The model is ``yhat(t) = F(phi(t); theta)`` with the regressor

    phi(t) = [yhat(t-1) .. yhat(t-na),  u_1(t-nk_1) .. u_1(t-nk_1-nb_1+1),  u_2(...) ...]

built from its own past *simulated* outputs (output error, or simulation, model), so
training minimises the free-run simulation error, the quantity the paper reports.
``F`` is the one-hidden-layer tanh network of :mod:`.mlp`, trained in normalised units
(zero mean, unit standard deviation per signal, the scaling stored in the model).

Training, as NNSYSID does it: each restart draws random weights, fits them first as a
NARX model (one step ahead, measured outputs in the regressor: a static, well-conditioned
least-squares problem), then refines them as an OE model with Levenberg-Marquardt using
the true gradient through the recursion (:func:`.problems.nnoe_sensitivities`). The best
restart, by criterion, is kept.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from . import mlp
from .errors import IdentificationError, NotFittedError
from .fpe import effective_parameters, fpe
from .marquardt import MarquardtResult, marquardt
from .problems import NarxProblem, OutputErrorProblem, input_regressors, output_lags


def _check_structure(na: int, nb: Sequence[int], nk: Sequence[int], hidden: int) -> None:
    if int(na) != na or na < 0:
        raise IdentificationError(f"na must be a non-negative integer, got {na!r}")
    if len(nb) != len(nk) or len(nb) == 0:
        raise IdentificationError(
            f"nb and nk need one entry per input (at least one), got nb={list(nb)} nk={list(nk)}"
        )
    if any(int(b) != b or b < 0 for b in nb) or any(int(k) != k or k < 0 for k in nk):
        raise IdentificationError(f"nb and nk must be non-negative integers: {nb}, {nk}")
    if na + sum(nb) == 0:
        raise IdentificationError("the model has no regressors (na = 0 and all nb = 0)")
    if int(hidden) != hidden or hidden < 1:
        raise IdentificationError(f"hidden must be a positive integer, got {hidden!r}")


class NNOE:
    """Neural MISO output-error model, trained by Levenberg-Marquardt (NNSYSID ``nnoe``).

    Args:
        na: number of past (simulated) outputs in the regressor; 0 gives a static or FIR
            network of the inputs.
        nb: per input, number of past samples.
        nk: per input, delay in samples (0 means direct feedthrough).
        hidden: number of tanh hidden units.
        weight_decay: alpha of the weight-decay term alpha |theta|^2 (normalised units).
        seed: seeds the restarts; the same seed and data give the same model.
        restarts: number of random starts; the best final criterion wins.
        init: "narx" (fit one step ahead first, as NNSYSID) or "random".
        narx_iter: LM iterations for the NARX start.
        rel_tol: LM stops after a few accepted steps each improving less than this.
    """

    def __init__(
        self,
        na: int = 2,
        nb: Sequence[int] = (1,),
        nk: Sequence[int] = (1,),
        hidden: int = 5,
        weight_decay: float = 0.0,
        seed: int = 0,
        *,
        restarts: int = 3,
        init: str = "narx",
        narx_iter: int = 50,
        rel_tol: float = 1e-7,
    ) -> None:
        nb, nk = list(nb), list(nk)
        _check_structure(na, nb, nk, hidden)
        if init not in ("narx", "random"):
            raise IdentificationError(f"init must be 'narx' or 'random', got {init!r}")
        if restarts < 1:
            raise IdentificationError(f"restarts must be at least 1, got {restarts}")
        if not weight_decay >= 0:
            raise IdentificationError(f"weight_decay must be >= 0, got {weight_decay}")
        self.na = int(na)
        self.nb = [int(b) for b in nb]
        self.nk = [int(k) for k in nk]
        self.hidden = int(hidden)
        self.weight_decay = float(weight_decay)
        self.seed = int(seed)
        self.restarts = int(restarts)
        self.init = init
        self.narx_iter = int(narx_iter)
        self.rel_tol = float(rel_tol)
        self._raw: tuple[np.ndarray, np.ndarray, np.ndarray, float] | None = None

    # ----------------------------------------------------------------- structure
    @property
    def n_inputs(self) -> int:
        """Number of input signals (columns of u)."""
        return len(self.nb)

    @property
    def n_regressors(self) -> int:
        """Length of phi: ``na + sum(nb)``."""
        return self.na + sum(self.nb)

    @property
    def max_lag(self) -> int:
        """Samples of history phi(t) needs: ``max(na, nk_i + nb_i - 1)``."""
        lags = [k + b - 1 for b, k in zip(self.nb, self.nk, strict=True) if b > 0]
        return max([self.na, *lags])

    @property
    def n_params(self) -> int:
        """Number of weights and biases."""
        return mlp.n_params(self.n_regressors, self.hidden)

    def regressor_names(self, output: str = "y", inputs: Sequence[str] | None = None) -> list[str]:
        """Readable names of phi's entries, e.g. ``["speed(k-1)", "pump_position(k-1)"]``."""
        inputs = list(inputs) if inputs is not None else [f"u{i + 1}" for i in range(self.n_inputs)]

        def lag(name: str, k: int) -> str:
            return f"{name}(k)" if k == 0 else f"{name}(k-{k})"

        names = [lag(output, k) for k in range(1, self.na + 1)]
        for name, b, k in zip(inputs, self.nb, self.nk, strict=True):
            names += [lag(name, k + j) for j in range(b)]
        return names

    def structure(self) -> dict[str, Any]:
        """The configuration as a JSON-serialisable dict (what model.json stores)."""
        return {
            "na": self.na,
            "nb": self.nb,
            "nk": self.nk,
            "hidden": self.hidden,
            "weight_decay": self.weight_decay,
            "seed": self.seed,
            "restarts": self.restarts,
            "init": self.init,
            "narx_iter": self.narx_iter,
            "rel_tol": self.rel_tol,
        }

    # ----------------------------------------------------------------- data checks
    def _as_inputs(self, u: Any, what: str = "u") -> np.ndarray:
        arr = np.asarray(u, dtype=float)
        if arr.ndim == 1 and self.n_inputs == 1:
            arr = arr[:, None]
        if arr.ndim != 2 or arr.shape[1] != self.n_inputs:
            raise IdentificationError(
                f"{what} must have shape (N, {self.n_inputs}) for this model, got {arr.shape}"
            )
        if not np.all(np.isfinite(arr)):
            raise IdentificationError(f"{what} contains NaN or infinite values")
        return arr

    def _as_output(self, y: Any, n: int, what: str = "y") -> np.ndarray:
        arr = np.asarray(y, dtype=float)
        if arr.ndim == 2 and arr.shape[1] == 1:
            arr = arr[:, 0]
        if arr.ndim != 1 or arr.shape[0] != n:
            raise IdentificationError(f"{what} must have shape ({n},) to match u, got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise IdentificationError(f"{what} contains NaN or infinite values")
        return arr

    # ----------------------------------------------------------------- training
    def fit(self, u: Any, y: Any, max_iter: int = 200) -> NNOE:
        """Train on inputs ``u`` (N x n_u) and output ``y`` (N,) by output-error LM.

        The first ``max_lag`` measured outputs start the simulation; the criterion covers
        the remaining ``N - max_lag`` samples. The restart of lowest criterion is kept.

        Args:
            u: inputs, one column per input (a 1-D array for a single input).
            y: the measured output.
            max_iter: LM trial steps of the output-error fit, per restart.

        Returns:
            ``self``, with the weights and the fit's statistics (``mse_``, ``fpe_``, ...).

        Raises:
            IdentificationError: bad data, fewer residuals than parameters, or a
                negative ``max_iter``.
        """
        started = time.perf_counter()
        u = self._as_inputs(u)
        y = self._as_output(y, u.shape[0])
        M = y.shape[0] - self.max_lag
        p = self.n_params
        if p >= M:
            raise IdentificationError(
                f"too little data: {y.shape[0]} samples give {M} residuals for {p} parameters "
                f"(need more samples than parameters; shorten the structure or record longer)"
            )
        if max_iter < 0:
            raise IdentificationError(f"max_iter must be >= 0, got {max_iter}")
        oe, narx, scaling = self._problems(u, y)
        best: MarquardtResult | None = None
        runs = []
        for r in range(self.restarts):
            result, run = self._restart(r, oe, narx, max_iter, float(scaling["y_std"]))
            runs.append(run)
            if best is None or result.criterion < best.criterion:
                best = result
        assert best is not None
        self._keep(best, scaling, M)
        self.restarts_ = runs
        self.fit_seconds_ = time.perf_counter() - started
        return self

    def _restart(
        self, r: int, oe: OutputErrorProblem, narx: NarxProblem, max_iter: int, y_std: float
    ) -> tuple[MarquardtResult, dict[str, Any]]:
        """Restart ``r``: random weights, the NARX start, then output-error LM.

        ``y_std`` (the output's scale) gives the restart's MSE in output units.
        """
        decay = self.weight_decay
        rng = np.random.default_rng([self.seed, r])
        theta0 = mlp.init_params(rng, self.n_regressors, self.hidden)
        narx_iters = 0
        if self.init == "narx" and self.na > 0 and self.narx_iter > 0:
            start = marquardt(narx, theta0, max_iter=self.narx_iter, decay=decay)
            theta0, narx_iters = start.theta, start.n_iter
        oe.forget_reference()
        result = marquardt(oe, theta0, max_iter=max_iter, decay=decay, rel_tol=self.rel_tol)
        run = {
            "restart": r,
            "criterion": result.criterion,
            "mse": result.sse / oe.target.size * y_std**2,
            "narx_iter": narx_iters,
            "oe_iter": result.n_iter,
            "stop": result.stop_reason,
        }
        return result, run

    def _keep(self, best: MarquardtResult, scaling: dict[str, np.ndarray], M: int) -> None:
        """Install the best restart's weights and its statistics (FPE, history, ...)."""
        decay = self.weight_decay
        y_std = float(scaling["y_std"])
        p = self.n_params
        gamma = effective_parameters(best.jacobian, decay) if decay > 0 else None
        self.theta_ = best.theta
        W1, w2 = mlp.unpack(self.theta_, self.n_regressors, self.hidden)
        self.weights_ = {"W1": W1, "w2": w2}
        self.scaling_ = scaling
        self.criterion_ = best.criterion  # LM criterion, normalised units
        self.mse_ = best.sse / M * y_std**2  # in the output's units squared
        self.n_samples_ = M
        self.p_eff_ = gamma[0] if gamma else float(p)
        self.fpe_ = fpe(self.mse_, M, p, gamma=gamma)
        # 2 W y_std^2: the criterion after each accepted step in MSE units (with decay term)
        self.history_ = [2.0 * h * y_std**2 for h in best.history]
        self.n_iter_ = best.n_iter
        self.stop_reason_ = best.stop_reason
        self._raw = None

    def _problems(
        self, u: np.ndarray, y: np.ndarray
    ) -> tuple[OutputErrorProblem, NarxProblem, dict[str, np.ndarray]]:
        """The OE and NARX least-squares problems of checked data, and the scaling."""
        L = self.max_lag
        u_mean, u_std = u.mean(axis=0), u.std(axis=0)
        y_mean, y_std = float(y.mean()), float(y.std())
        u_std = np.where(u_std > 0, u_std, 1.0)  # a constant input carries no information
        y_std = y_std if y_std > 0 else 1.0
        un = (u - u_mean) / u_std
        yn = (y - y_mean) / y_std
        Xu = input_regressors(un, L, self.nb, self.nk, 0)
        target = yn[L:]
        oe = OutputErrorProblem(Xu, target, yn[L - self.na : L], self.na, self.hidden)
        narx = NarxProblem(np.hstack([output_lags(yn, L, self.na), Xu]), target, self.hidden)
        scaling = {
            "u_mean": u_mean,
            "u_std": u_std,
            "y_mean": np.array(y_mean),
            "y_std": np.array(y_std),
        }
        return oe, narx, scaling

    @property
    def fpe(self) -> float:
        """Final Prediction Error of the fitted model (output units squared)."""
        self._check_fitted()
        return self.fpe_

    def _check_fitted(self) -> None:
        if not hasattr(self, "theta_"):
            raise NotFittedError("this NNOE has no weights yet: call fit() or load a model")

    def set_weights(self, theta: np.ndarray, scaling: dict[str, np.ndarray]) -> None:
        """Install weights and scaling (used by :func:`load_model`); no training info."""
        theta = np.asarray(theta, dtype=float).ravel()
        if theta.size != self.n_params:
            raise IdentificationError(f"expected {self.n_params} weights, got {theta.size}")
        self.theta_ = theta.copy()
        W1, w2 = mlp.unpack(self.theta_, self.n_regressors, self.hidden)
        self.weights_ = {"W1": W1, "w2": w2}
        self.scaling_ = {k: np.asarray(v, dtype=float) for k, v in scaling.items()}
        self._raw = None

    # ----------------------------------------------------------------- simulation
    def simulate(self, u: Any, y0: Any = ()) -> np.ndarray:
        """Free-run simulation from the initial outputs ``y0``; returns (N,).

        ``y0`` holds the first ``n0 >= na`` measured outputs (``y[:m.na]`` is enough;
        ``y[:m.max_lag]`` reproduces the training start exactly). They are copied to the
        result; the model computes samples ``n0 .. N-1``, holding ``u`` at its first
        sample where the regressor reaches before sample 0.
        """
        self._check_fitted()
        u = self._as_inputs(u)
        y0 = np.atleast_1d(np.asarray(y0, dtype=float))
        n0 = y0.shape[0]
        N = u.shape[0]
        if y0.ndim != 1 or n0 < self.na or n0 > N:
            raise IdentificationError(
                f"y0 must hold between na={self.na} and N={N} initial outputs, got {y0.shape}"
            )
        if not np.all(np.isfinite(y0)):
            raise IdentificationError("y0 contains NaN or infinite values")
        sc = self.scaling_
        y_mean, y_std = float(sc["y_mean"]), float(sc["y_std"])
        un = (u - sc["u_mean"]) / sc["u_std"]
        yn0 = (y0 - y_mean) / y_std
        Xu = input_regressors(un, n0, self.nb, self.nk, self.max_lag)
        problem = OutputErrorProblem(Xu, np.empty(0), yn0[n0 - self.na :], self.na, self.hidden)
        out = np.empty(N)
        out[:n0] = y0
        out[n0:] = problem.simulate(self.theta_) * y_std + y_mean
        return out

    # ----------------------------------------------------------------- one step, raw units
    def _raw_weights(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        """Weights with the normalisation folded in, for cheap single-step evaluation.

        With phi_n = (phi - m) / s and y = y_s yn + y_m:
        W1raw = W1 / s, b1raw = b1 - W1raw m, w2raw = y_s w2, b2raw = y_s b2 + y_m.
        """
        if self._raw is None:
            self._check_fitted()
            sc = self.scaling_
            m = np.concatenate(
                [np.full(self.na, float(sc["y_mean"])), np.repeat(sc["u_mean"], self.nb)]
            )
            s = np.concatenate(
                [np.full(self.na, float(sc["y_std"])), np.repeat(sc["u_std"], self.nb)]
            )
            W1, w2 = self.weights_["W1"], self.weights_["w2"]
            W1raw = W1[:, :-1] / s
            b1raw = W1[:, -1] - W1raw @ m
            y_s, y_m = float(sc["y_std"]), float(sc["y_mean"])
            self._raw = (W1raw, b1raw, y_s * w2[:-1], y_s * float(w2[-1]) + y_m)
        return self._raw

    def regressor(self, y_past: Sequence[float], u_past: Sequence[Sequence[float]]) -> np.ndarray:
        """Assemble phi(t) from histories given most recent first.

        Args:
            y_past: ``[y(t-1), y(t-2), ...]``, at least na values.
            u_past: per input ``[u_i(t), u_i(t-1), ...]`` (note: starts at lag 0),
                at least ``nk_i + nb_i`` values where nb_i > 0.
        """
        parts = [np.asarray(y_past[: self.na], dtype=float)]
        for hist, b, k in zip(u_past, self.nb, self.nk, strict=True):
            parts.append(np.asarray(hist[k : k + b], dtype=float))
        phi = np.concatenate(parts)
        if phi.shape[0] != self.n_regressors:
            raise IdentificationError(
                f"histories too short for the regressor: got {phi.shape[0]} of "
                f"{self.n_regressors} values"
            )
        return phi

    def predict_step(self, phi: np.ndarray) -> float:
        """y(t) = F(phi(t)) for a raw (unnormalised) regressor vector."""
        W1, b1, w2, b2 = self._raw_weights()
        return float(w2 @ np.tanh(W1 @ phi + b1) + b2)

    def regressor_gradient(self, phi: np.ndarray) -> np.ndarray:
        """The gradient d y(t) / d phi(t) in raw units, in phi's order."""
        W1, b1, w2, _ = self._raw_weights()
        h = np.tanh(W1 @ phi + b1)
        grad: np.ndarray = (w2 * (1.0 - h * h)) @ W1
        return grad

    def __repr__(self) -> str:
        return (
            f"NNOE(na={self.na}, nb={self.nb}, nk={self.nk}, hidden={self.hidden}, "
            f"weight_decay={self.weight_decay}, seed={self.seed})"
        )
