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
restart, by criterion, is kept. With ``screen_iter > 0`` each restart is screened first
(its NARX start and ``screen_iter`` OE steps) and only the best of them goes on to
``max_iter``, the others costing ``screen_iter`` steps instead of ``max_iter``; off by
default, because a start behind after a few steps often ends ahead (:data:`SCREEN_ITER`).
"""

from __future__ import annotations

import copy
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from diesel_ros.fixed_order import dot, matvec, vecmat

from . import mlp
from .blas import on_one_blas_thread
from .errors import IdentificationError, NotFittedError
from .fpe import effective_parameters, fpe
from .marquardt import Marquardt, MarquardtResult, marquardt
from .problems import NarxProblem, OutputErrorProblem, input_regressors, max_lag
from .segments import Segment, SegmentsProblem, scaling, training_problems

#: (na, nb, nk, hidden) as checked integers: the shape of the network.
_Structure = tuple[int, list[int], list[int], int]

#: The constructor's arguments, in order: what get_params returns and set_params takes.
PARAMS = ("na", "nb", "nk", "hidden", "weight_decay", "seed", "restarts", "init",
          "narx_iter", "rel_tol", "screen_iter")

#: ``screen_iter``'s default: no screening, every start runs to ``max_iter``. On the
#: fit-search systems (diesel_ros/benchmarks/fit_search.py, 46 structures x 2 seeds, 3
#: starts each) the start of lowest criterion after 10 / 30 / 50 OE steps was the one of
#: lowest final criterion in 61 / 68 / 74 of 92 fits, and the criterion kept was 4.4 /
#: 3.4 / 2.1 % higher on average (up to twice as high on Bouc-Wen, whose starts cross
#: late), for 40 / 54 / 67 % of the work: a trade a caller may choose, not a default
#: (``python -m diesel_ros.benchmarks.screening``).
SCREEN_ITER = 0


def _check_params(m: NNOE) -> None:
    """Every constructor argument of ``m``, checked (the scikit-learn place: in ``fit``)."""
    check_structure(m.na, m.nb, m.nk, m.hidden)
    if m.init not in ("narx", "random"):
        raise IdentificationError(f"init must be 'narx' or 'random', got {m.init!r}")
    if not _is_int(m.restarts) or m.restarts < 1:
        raise IdentificationError(f"restarts must be an integer of at least 1, got {m.restarts!r}")
    if not _is_int(m.narx_iter) or m.narx_iter < 0:
        raise IdentificationError(f"narx_iter must be a non-negative integer, got {m.narx_iter!r}")
    if not _is_int(m.screen_iter) or m.screen_iter < 0:
        raise IdentificationError(
            f"screen_iter must be a non-negative integer (0: no screening), got {m.screen_iter!r}")
    if not _is_int(m.seed):
        raise IdentificationError(f"seed must be an integer, got {m.seed!r}")
    for name in ("weight_decay", "rel_tol"):
        value = getattr(m, name)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not value >= 0:
            raise IdentificationError(f"{name} must be a number >= 0, got {value!r}")


def check_structure(na: Any, nb: Any, nk: Any, hidden: Any) -> None:
    """Refuse a structure that describes no network, with what is wrong.

    Raises:
        IdentificationError: na, nb, nk or hidden out of range, or nb and nk of
            different lengths.
    """
    try:
        nb, nk = list(nb), list(nk)
    except TypeError:
        raise IdentificationError(
            f"nb and nk must be sequences, one entry per input, got nb={nb!r} nk={nk!r}"
        ) from None
    if not _is_int(na) or na < 0:
        raise IdentificationError(f"na must be a non-negative integer, got {na!r}")
    if len(nb) != len(nk) or len(nb) == 0:
        raise IdentificationError(
            f"nb and nk need one entry per input (at least one), got nb={nb} nk={nk}"
        )
    if not all(_is_int(v) and v >= 0 for v in nb + nk):
        raise IdentificationError(f"nb and nk must be non-negative integers: {nb}, {nk}")
    if na + sum(nb) == 0:
        raise IdentificationError("the model has no regressors (na = 0 and all nb = 0)")
    if not _is_int(hidden) or hidden < 1:
        raise IdentificationError(f"hidden must be a positive integer, got {hidden!r}")


def _is_int(value: Any) -> bool:
    """An integer, or a float that holds one (2.0 from a JSON file); never a bool."""
    return (isinstance(value, (int, np.integer, float, np.floating))
            and not isinstance(value, bool) and float(value).is_integer())


class NNOE:
    """Neural MISO output-error model, trained by Levenberg-Marquardt (NNSYSID ``nnoe``).

    A scikit-learn style estimator: the constructor only stores its arguments, ``fit``
    checks them, :meth:`get_params` / :meth:`set_params` read and change them, and
    :func:`clone` makes an unfitted copy; what training learns ends in ``_``
    (``theta_``, ``mse_``, ``fpe_``, ...).

    Args:
        na: number of past (simulated) outputs in the regressor; 0 gives a static or FIR
            network of the inputs.
        nb: per input, number of past samples.
        nk: per input, delay in samples (0 means direct feedthrough).
        hidden: number of tanh hidden units.
        weight_decay: alpha of the weight-decay term alpha |theta|^2 (normalised units).
        seed: seeds the restarts; the same seed and data give the same model.
        restarts: number of random starts; the lowest criterion wins.
        init: "narx" (fit one step ahead first, as NNSYSID) or "random".
        narx_iter: LM iterations for the NARX start.
        rel_tol: LM stops after a few accepted steps each improving less than this.
        screen_iter: with several restarts, OE trial steps each start gets before the
            one of lowest criterion alone goes on to ``max_iter`` (the others are
            dropped); 0 (the default, :data:`SCREEN_ITER` says why) runs every start to
            ``max_iter``. One restart is never screened.
    """

    #: how many trained starts this network averages (:func:`.ensemble.merge_starts`);
    #: 1 for a network trained as one
    merged_starts_: int = 1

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
        screen_iter: int = SCREEN_ITER,
    ) -> None:
        self.na = na
        self.nb = nb
        self.nk = nk
        self.hidden = hidden
        self.weight_decay = weight_decay
        self.seed = seed
        self.restarts = restarts
        self.init = init
        self.narx_iter = narx_iter
        self.rel_tol = rel_tol
        self.screen_iter = screen_iter
        self._raw: tuple[np.ndarray, np.ndarray, np.ndarray, float] | None = None

    # ----------------------------------------------------------------- parameters
    def get_params(self, deep: bool = True) -> dict[str, Any]:
        """The constructor's arguments as stored (``deep`` is scikit-learn's; no effect)."""
        return {name: getattr(self, name) for name in PARAMS}

    def set_params(self, **params: Any) -> NNOE:
        """Change constructor arguments; checked by the next ``fit``. Returns ``self``.

        Raises:
            IdentificationError: a name that is not a constructor argument.
        """
        unknown = sorted(set(params) - set(PARAMS))
        if unknown:
            raise IdentificationError(
                f"NNOE has no parameter {', '.join(map(repr, unknown))} "
                f"(its parameters: {', '.join(PARAMS)})"
            )
        for name, value in params.items():
            setattr(self, name, value)
        self._raw = None
        return self

    def validate(self) -> NNOE:
        """Check every constructor argument now (``fit`` does it too); returns ``self``.

        For code that builds models from stored or user data and wants the error before
        any work starts.

        Raises:
            IdentificationError: an argument out of range, with what is wrong.
        """
        _check_params(self)
        return self

    # ----------------------------------------------------------------- structure
    @property
    def n_inputs(self) -> int:
        """Number of input signals (columns of u)."""
        return len(self.nb)

    @property
    def n_regressors(self) -> int:
        """Length of phi: ``na + sum(nb)``."""
        return int(self.na) + int(sum(self.nb))

    @property
    def max_lag(self) -> int:
        """Samples of history phi(t) needs: ``max(na, nk_i + nb_i - 1)``."""
        return int(max_lag(self.na, self.nb, self.nk))

    @property
    def n_params(self) -> int:
        """Number of weights and biases."""
        return mlp.n_params(self.n_regressors, int(self.hidden))

    def regressor_names(self, output: str = "y", inputs: Sequence[str] | None = None) -> list[str]:
        """Readable names of phi's entries, e.g. ``["speed(k-1)", "pump_position(k-1)"]``."""
        inputs = list(inputs) if inputs is not None else [f"u{i + 1}" for i in range(self.n_inputs)]

        def lag(name: str, k: int) -> str:
            return f"{name}(k)" if k == 0 else f"{name}(k-{k})"

        names = [lag(output, k) for k in range(1, int(self.na) + 1)]
        for name, b, k in zip(inputs, self.nb, self.nk, strict=True):
            names += [lag(name, int(k) + j) for j in range(int(b))]
        return names

    def structure(self) -> dict[str, Any]:
        """The checked configuration as a JSON-serialisable dict (what model.json stores)."""
        _check_params(self)
        return {
            "na": int(self.na),
            "nb": [int(b) for b in self.nb],
            "nk": [int(k) for k in self.nk],
            "hidden": int(self.hidden),
            "weight_decay": float(self.weight_decay),
            "seed": int(self.seed),
            "restarts": int(self.restarts),
            "init": self.init,
            "narx_iter": int(self.narx_iter),
            "rel_tol": float(self.rel_tol),
            "screen_iter": int(self.screen_iter),
        }

    # ----------------------------------------------------------------- data checks
    def check_inputs(self, u: Any, what: str = "u") -> np.ndarray:
        """``u`` as a finite float array of shape (N, n_inputs); a 1-D array for one input.

        Raises:
            IdentificationError: another shape, NaN or infinite values.
        """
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

    def check_output(self, y: Any, n: int, what: str = "y") -> np.ndarray:
        """``y`` as a finite float array of shape (n,) (an (n, 1) column is accepted).

        Raises:
            IdentificationError: another length, NaN or infinite values.
        """
        arr = np.asarray(y, dtype=float)
        if arr.ndim == 2 and arr.shape[1] == 1:
            arr = arr[:, 0]
        if arr.ndim != 1 or arr.shape[0] != n:
            raise IdentificationError(f"{what} must have shape ({n},) to match u, got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise IdentificationError(f"{what} contains NaN or infinite values")
        return arr

    def check_segments(self, segments: Sequence[Segment]) -> list[Segment]:
        """Checked float arrays of every record; each must be longer than ``max_lag``.

        Raises:
            IdentificationError: no record, a bad array, or a record too short.
        """
        several = len(segments) > 1
        checked = []
        for i, (u, y) in enumerate(segments):
            record = f"record {i + 1}" if several else "the record"
            where = f"{record}: " if several else ""
            u = self.check_inputs(u, f"{where}u")
            y = self.check_output(y, u.shape[0], f"{where}y")
            if u.shape[0] <= self.max_lag:
                raise IdentificationError(
                    f"{record} has {u.shape[0]} samples, the structure needs more than "
                    f"max_lag = {self.max_lag}"
                )
            checked.append((u, y))
        if not checked:
            raise IdentificationError("no records to fit")
        return checked

    # ----------------------------------------------------------------- training
    def fit(self, u: Any, y: Any, max_iter: int = 200) -> NNOE:
        """Train on inputs ``u`` (N x n_u) and output ``y`` (N,) by output-error LM.

        The first ``max_lag`` measured outputs start the simulation; the criterion covers
        the remaining ``N - max_lag`` samples. The restart of lowest criterion is kept
        (after screening, :meth:`fit_segments`).
        The solves run on one BLAS thread (:mod:`.blas`), the caller's limits restored.

        Args:
            u: inputs, one column per input (a 1-D array for a single input).
            y: the measured output.
            max_iter: LM trial steps of the output-error fit (of the start that goes on).

        Returns:
            ``self``, with the weights and the fit's statistics (``mse_``, ``fpe_``, ...).

        Raises:
            IdentificationError: bad parameters, bad data, fewer residuals than
                parameters, or a negative ``max_iter``.
        """
        _check_params(self)
        u = self.check_inputs(u)
        return self.fit_segments([(u, self.check_output(y, u.shape[0]))], max_iter)

    @on_one_blas_thread
    def fit_segments(self, segments: Sequence[Segment], max_iter: int = 200) -> NNOE:
        """:meth:`fit` over several separate records; returns ``self``.

        Each record starts its own simulation from its own first ``max_lag`` outputs, so
        no regressor reaches from one record into the next; the scaling is computed over
        all of them together (:mod:`.segments`). One record is exactly :meth:`fit`.

        Restarts: each start gets its NARX fit and ``screen_iter`` OE trial steps; the
        one of lowest criterion then goes on to ``max_iter`` from the very state it
        stopped in (:class:`~.marquardt.Marquardt`), so the weights kept are exactly
        those a full run of that start alone gives, and the others cost
        ``screen_iter`` steps instead of ``max_iter``. ``restarts_`` lists every start
        (``"stop": "screened_out"`` for the ones dropped, with their criterion then;
        ``screen_criterion``: every start's criterion after screening).

        Raises:
            IdentificationError: bad parameters, bad data, a record too short for the
                structure, fewer residuals than parameters, or a negative ``max_iter``.
        """
        started = time.perf_counter()
        _check_params(self)
        checked = self.check_segments(segments)
        L, p = self.max_lag, self.n_params
        M = sum(y.shape[0] - L for _, y in checked)
        if p >= M:
            n = sum(y.shape[0] for _, y in checked)
            raise IdentificationError(
                f"too little data: {M} residuals for {p} parameters ({n} samples in "
                f"{len(checked)} record(s), the first max_lag = {L} of each only start the "
                f"simulation): record longer or choose a smaller structure"
            )
        if max_iter < 0:
            raise IdentificationError(f"max_iter must be >= 0, got {max_iter}")
        oe, narx, scale = self.training_problems(checked)
        restarts, screen = int(self.restarts), int(self.screen_iter)
        screen = min(screen, max_iter) if restarts > 1 and screen > 0 else max_iter
        y_std = float(scale["y_std"])
        best: tuple[Marquardt, int] | None = None
        runs, lms = [], []
        for r in range(restarts):
            lm, narx_iters = self._start(r, oe, narx)
            result = lm.run(screen)
            lms.append(lm)
            runs.append(self._record(r, result, narx_iters, oe.target.size, y_std))
            if screen < max_iter:
                runs[-1]["screen_criterion"] = result.criterion
            if best is None or result.criterion < best[0].criterion:
                best = (lm, r)  # strict: the first of equal criteria stays
        assert best is not None
        final = best[0].run(max_iter)
        for run in runs:
            if run["restart"] != best[1]:
                run["stop"] = "screened_out" if screen < max_iter else run["stop"]
            else:
                run.update(self._record(best[1], final, run["narx_iter"], oe.target.size,
                                        y_std))
        self._keep(final, scale, M)
        self.restarts_ = runs
        # every start that ran to max_iter (all unless screened), in start order, with its
        # criterion: what :func:`.ensemble.merge_starts` averages
        self.start_weights_ = [lm.theta for lm in lms if screen >= max_iter or lm is best[0]]
        self.start_criteria_ = [lm.criterion for lm in lms
                                if screen >= max_iter or lm is best[0]]
        self.fit_seconds_ = time.perf_counter() - started
        return self

    def training_problems(
        self, segments: Sequence[Segment]
    ) -> tuple[OutputErrorProblem | SegmentsProblem, NarxProblem, dict[str, np.ndarray]]:
        """The OE and NARX least-squares problems a fit on checked records solves.

        Returns ``(oe, narx, scaling)``; for benchmarks and diagnostics that run
        :func:`~.marquardt.marquardt` on the same problem as :meth:`fit`.
        """
        scale = scaling(segments)
        oe, narx = training_problems(segments, scale, int(self.na), [int(b) for b in self.nb],
                                     [int(k) for k in self.nk], int(self.hidden))
        return oe, narx, scale

    def _start(
        self, r: int, oe: OutputErrorProblem | SegmentsProblem, narx: NarxProblem
    ) -> tuple[Marquardt, int]:
        """Start ``r``: random weights, the NARX start, and its output-error LM, not run yet.

        The LM gets its own fork of ``oe`` (its own reference trajectory), so it can be
        run on after other starts ran. Returns it and the NARX fit's trial steps.
        """
        decay = float(self.weight_decay)
        rng = np.random.default_rng([int(self.seed), r])
        theta0 = mlp.init_params(rng, self.n_regressors, int(self.hidden))
        narx_iters = 0
        if self.init == "narx" and self.na > 0 and self.narx_iter > 0:
            start = marquardt(narx, theta0, max_iter=int(self.narx_iter), decay=decay)
            theta0, narx_iters = start.theta, start.n_iter
        lm = Marquardt(oe.fork(), theta0, decay=decay, rel_tol=float(self.rel_tol))
        return lm, narx_iters

    @staticmethod
    def _record(r: int, result: MarquardtResult, narx_iters: int, M: int,
                y_std: float) -> dict[str, Any]:
        """What ``restarts_`` says of start ``r``; ``y_std`` gives its MSE in output units."""
        return {
            "restart": r,
            "criterion": result.criterion,
            "mse": result.sse / M * y_std**2,
            "narx_iter": narx_iters,
            "oe_iter": result.n_iter,
            "stop": result.stop_reason,
        }

    def _keep(self, best: MarquardtResult, scale: dict[str, np.ndarray], M: int) -> None:
        """Install the best restart's weights and its statistics (FPE, history, ...)."""
        decay = float(self.weight_decay)
        y_std = float(scale["y_std"])
        p = self.n_params
        gamma = effective_parameters(best.jacobian, decay) if decay > 0 else None
        self._install(best.theta, scale)
        #: free-weight mask of a pruned network (:mod:`.prune`); None: every weight free
        self.mask_: np.ndarray | None = None
        self.criterion_ = best.criterion  # LM criterion, normalised units
        self.mse_ = best.sse / M * y_std**2  # in the output's units squared
        self.n_samples_ = M
        self.p_eff_ = gamma[0] if gamma else float(p)
        self.fpe_ = fpe(self.mse_, M, p, gamma=gamma)
        # 2 W y_std^2: the criterion after each accepted step in MSE units (with decay term)
        self.history_ = [2.0 * h * y_std**2 for h in best.history]
        self.n_iter_ = best.n_iter
        self.stop_reason_ = best.stop_reason

    @property
    def fpe(self) -> float:
        """Final Prediction Error of the fitted model (output units squared)."""
        self.check_fitted()
        return self.fpe_

    def check_fitted(self) -> _Structure:
        """The structure the weights belong to, as checked integers.

        Refused when there are no weights, or when ``set_params`` changed the structure
        since they were set (they no longer fit it).
        """
        if not hasattr(self, "theta_"):
            raise NotFittedError("this NNOE has no weights yet: call fit() or load a model")
        fitted = self.fitted_structure_
        if (self.na, list(self.nb), list(self.nk), self.hidden) != fitted:
            raise NotFittedError(
                f"the structure changed since the weights were set (they are for na={fitted[0]} "
                f"nb={fitted[1]} nk={fitted[2]} hidden={fitted[3]}): call fit() again"
            )
        return fitted

    def _install(self, theta: np.ndarray, scale: dict[str, np.ndarray]) -> None:
        """Weights, scaling and the structure they belong to (of checked parameters)."""
        self.fitted_structure_: _Structure = (
            int(self.na), [int(b) for b in self.nb], [int(k) for k in self.nk], int(self.hidden))
        self.theta_ = theta
        W1, w2 = mlp.unpack(self.theta_, self.n_regressors, int(self.hidden))
        self.weights_ = {"W1": W1, "w2": w2}
        self.scaling_ = scale
        self._raw = None

    def set_weights(self, theta: np.ndarray, scaling: dict[str, np.ndarray],
                    mask: np.ndarray | None = None) -> None:
        """Install weights and scaling (used by :func:`load_model`); no training info.

        ``mask`` (True: a free weight) marks the weights OBS pruning removed
        (:mod:`.prune`); they must be zero, and retraining keeps them so.

        Raises:
            IdentificationError: bad parameters, a weight count that does not match, or a
                mask of another size or whose removed weights are not zero.
        """
        _check_params(self)
        theta = np.asarray(theta, dtype=float).ravel()
        if theta.size != self.n_params:
            raise IdentificationError(f"expected {self.n_params} weights, got {theta.size}")
        if mask is not None:
            mask = np.asarray(mask, dtype=bool).ravel()
            if mask.size != theta.size or np.any(theta[~mask] != 0.0):
                raise IdentificationError("the mask must have one entry per weight, and the "
                                          "weights it removes must be zero")
            mask = mask.copy()
        self._install(theta.copy(), {k: np.asarray(v, dtype=float) for k, v in scaling.items()})
        self.mask_ = mask

    # ----------------------------------------------------------------- simulation
    def simulate(self, u: Any, y0: Any = ()) -> np.ndarray:
        """Free-run simulation from the initial outputs ``y0``; returns (N,).

        ``y0`` holds the first ``n0 >= na`` measured outputs (``y[:m.na]`` is enough;
        ``y[:m.max_lag]`` reproduces the training start exactly). They are copied to the
        result; the model computes samples ``n0 .. N-1``, holding ``u`` at its first
        sample where the regressor reaches before sample 0.
        """
        na, nb, nk, hidden = self.check_fitted()
        u = self.check_inputs(u)
        y0 = np.atleast_1d(np.asarray(y0, dtype=float))
        n0 = y0.shape[0]
        N = u.shape[0]
        if y0.ndim != 1 or n0 < na or n0 > N:
            raise IdentificationError(
                f"y0 must hold between na={na} and N={N} initial outputs, got {y0.shape}"
            )
        if not np.all(np.isfinite(y0)):
            raise IdentificationError("y0 contains NaN or infinite values")
        sc = self.scaling_
        y_mean, y_std = float(sc["y_mean"]), float(sc["y_std"])
        un = (u - sc["u_mean"]) / sc["u_std"]
        yn0 = (y0 - y_mean) / y_std
        Xu = input_regressors(un, n0, nb, nk, max_lag(na, nb, nk))
        problem = OutputErrorProblem(Xu, np.empty(0), yn0[n0 - na :], na, hidden)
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
            na, nb, _, _ = self.check_fitted()
            sc = self.scaling_
            m = np.concatenate([np.full(na, float(sc["y_mean"])), np.repeat(sc["u_mean"], nb)])
            s = np.concatenate([np.full(na, float(sc["y_std"])), np.repeat(sc["u_std"], nb)])
            W1, w2 = self.weights_["W1"], self.weights_["w2"]
            W1raw = W1[:, :-1] / s
            b1raw = W1[:, -1] - matvec(W1raw, m)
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
        na, nb, nk = int(self.na), self.nb, self.nk
        parts = [np.asarray(y_past[:na], dtype=float)]
        for hist, b, k in zip(u_past, nb, nk, strict=True):
            parts.append(np.asarray(hist[int(k) : int(k) + int(b)], dtype=float))
        phi = np.concatenate(parts)
        if phi.shape[0] != self.n_regressors:
            raise IdentificationError(
                f"histories too short for the regressor: got {phi.shape[0]} of "
                f"{self.n_regressors} values"
            )
        return phi

    def predict_step(self, phi: np.ndarray) -> float:
        """y(t) = F(phi(t)) for a raw (unnormalised) regressor vector.

        One sample of a plant or a controller's model: its products run in a fixed order
        (:mod:`diesel_ros.fixed_order`), so a closed loop through it gives the same bits
        whatever BLAS kernel the machine picks.
        """
        W1, b1, w2, b2 = self._raw_weights()
        return dot(w2, np.tanh(matvec(W1, phi) + b1)) + b2

    def regressor_gradient(self, phi: np.ndarray) -> np.ndarray:
        """The gradient d y(t) / d phi(t) in raw units, in phi's order."""
        W1, b1, w2, _ = self._raw_weights()
        h = np.tanh(matvec(W1, phi) + b1)
        return vecmat(w2 * (1.0 - h * h), W1)

    def __repr__(self) -> str:
        return (
            f"NNOE(na={self.na}, nb={self.nb}, nk={self.nk}, hidden={self.hidden}, "
            f"weight_decay={self.weight_decay}, seed={self.seed})"
        )


def clone(model: NNOE) -> NNOE:
    """An unfitted NNOE with the same parameters (scikit-learn's ``clone``).

    The parameters are copied, so changing the copy's (``set_params``) leaves
    ``model`` as it was.
    """
    return type(model)(**copy.deepcopy(model.get_params()))
