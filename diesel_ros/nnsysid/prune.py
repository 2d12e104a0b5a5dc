"""Optimal Brain Surgeon pruning of a trained NNOE (the method of NNSYSID's ``nnprune``).

A network that fits its record to the noise level can still carry weights the data
does not determine; the free run off the record then depends on them (a random start
picks them). OBS (Hassibi and Stork 1993, as Nørgaard et al. 2000 apply it to the
output-error criterion) removes them one at a time. With the criterion
``W = 1/(2M) [e'e + theta' D theta]`` and its Gauss-Newton Hessian ``H = (J'J + D)/M``
at a minimum, setting weight q to zero and re-minimising the quadratic model over the
others raises W by the saliency

    zeta_q = w_q^2 / (2 [H^-1]_qq),

with the others moved by ``delta theta = -w_q / [H^-1]_qq  H^-1 e_q``. Each step removes
the weight of smallest saliency, applies that correction, and retrains the remaining
weights for a few LM iterations (the quadratic model is only local). Every step's
network is scored, by its free-run RMSE on held-out records when given, else by its FPE
on the training record, and the best is kept.

Removed weights are held at exactly zero by :class:`MaskedProblem`, which lets
Levenberg-Marquardt see only the free ones; the model keeps the mask (``mask_``) so that
:func:`retrain` and a saved and reloaded model honour it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .errors import IdentificationError
from .fpe import fpe
from .marquardt import LeastSquaresProblem, marquardt
from .nnoe import NNOE
from .segments import Fold, Segment


class MaskedProblem:
    """A least-squares problem over the free weights only; removed ones stay zero.

    ``mask[i]`` is True for a free weight. LM works on the vector ``z = theta[mask]``;
    :meth:`full` puts it back into a full ``theta`` with zeros elsewhere, so no step
    can move a removed weight.
    """

    def __init__(self, problem: LeastSquaresProblem, mask: np.ndarray) -> None:
        self.problem = problem
        self.mask = np.asarray(mask, dtype=bool).copy()

    def full(self, z: np.ndarray) -> np.ndarray:
        """The full parameter vector of free weights ``z``."""
        theta = np.zeros(self.mask.size)
        theta[self.mask] = z
        return theta

    def residuals(self, theta: np.ndarray) -> tuple[np.ndarray, Any]:
        """Residuals of the full network with the removed weights at zero."""
        return self.problem.residuals(self.full(theta))

    def jacobian(self, theta: np.ndarray, cache: Any) -> np.ndarray:
        """The columns of the free weights of the full network's Jacobian."""
        J: np.ndarray = self.problem.jacobian(self.full(theta), cache)[:, self.mask]
        return J


def saliencies(
    theta: np.ndarray, J: np.ndarray, decay: np.ndarray, ridge: float = 1e-9
) -> tuple[np.ndarray, np.ndarray]:
    """OBS saliencies of every weight and the inverse Hessian they come from.

    Args:
        theta: the weights (all free).
        J: the Jacobian ``d yhat / d theta`` (M x p) at ``theta``.
        decay: the weight-decay diagonal D (p values).
        ridge: added to H's diagonal, relative to its mean, so that a singular H (a
            hidden unit whose output weight is zero has zero Jacobian columns) still
            inverts; those weights then get a saliency near zero and go first.

    Returns:
        ``(zeta, Hinv)`` with ``zeta_q = w_q^2 / (2 [H^-1]_qq)``, ``H = (J'J + D)/M``.
    """
    M, p = J.shape
    H = (J.T @ J + np.diag(decay)) / M
    H[np.diag_indices(p)] += ridge * max(float(np.mean(np.diag(H))), np.finfo(float).tiny)
    Hinv = np.linalg.inv(H)
    diag = np.diag(Hinv)
    zeta = theta**2 / (2.0 * diag)
    return zeta, Hinv


def obs_step(theta: np.ndarray, Hinv: np.ndarray, q: int) -> np.ndarray:
    """``theta`` with weight ``q`` removed and the others corrected by OBS."""
    new: np.ndarray = theta - theta[q] / Hinv[q, q] * Hinv[:, q]
    new[q] = 0.0  # exactly, not to rounding
    return new


@dataclass
class PruneResult:
    """What :func:`obs_prune` did: every step's score and the step kept."""

    kept: int  #: free weights of the kept network
    removed: list[int]  #: weight indices in the order they were removed
    trace: list[dict[str, Any]] = field(default_factory=list)
    by: str = "fpe"  #: "heldout" or "fpe"


def _free_run_sse(model: NNOE, held: Sequence[Segment], skip: int) -> tuple[float, int]:
    """Squared free-run errors on ``held`` summed, and their count (inf if it diverges).

    Each record starts from its first ``max(skip, max_lag)`` measured outputs, as the
    search's held-out scores do (``heldout.free_run_errors``, which imports this module).
    """
    sse, n = 0.0, 0
    for u, y in held:
        start = max(skip, model.max_lag)
        if len(y) > start:
            e = y[start:] - model.simulate(u, y[:start])[start:]
            sse, n = sse + float(e @ e), n + e.size
    return (sse if np.isfinite(sse) else np.inf), n


def obs_prune(
    model: NNOE,
    segments: Sequence[Segment],
    *,
    held: Sequence[Segment] | None = None,
    skip: int = 0,
    retrain_iter: int = 5,
    min_weights: int = 2,
    ridge: float = 1e-9,
    stop_ratio: float = 2.0,
    steps: int | None = None,
) -> PruneResult:
    """Prune the fitted ``model`` (trained on ``segments``) in place by OBS (module doc).

    Args:
        model: a fitted NNOE; its weights, mask and statistics are replaced by the kept
            step's.
        segments: the records it was trained on (the criterion being pruned).
        held: records to judge each step by free-run RMSE; None: by FPE on ``segments``.
        skip: held-out samples each free run starts from (see ``free_run_errors``).
        retrain_iter: LM iterations after each removal.
        min_weights: stop when this many weights are left.
        ridge: see :func:`saliencies`.
        stop_ratio: stop when the training MSE exceeds this factor times the unpruned
            one: the network no longer fits its record (on the Duffing benchmark the step
            that first broke the fit raised the MSE 600-fold, test RMSE 0.023 -> 0.50).
        steps: remove exactly this many weights and keep that network (no scoring; what
            :func:`pruning_count` chose on held-out data), or fewer when a stop applies.

    Raises:
        IdentificationError: an unfitted model, bad records, or a bad setting.
    """
    model.check_fitted()
    if retrain_iter < 0 or min_weights < 1 or not stop_ratio > 1 or (steps or 0) < 0:
        raise IdentificationError(
            f"retrain_iter must be >= 0, min_weights >= 1, stop_ratio > 1 and steps >= 0, "
            f"got {retrain_iter}, {min_weights}, {stop_ratio} and {steps}")
    checked = model.check_segments(segments)
    oe, _, scale = model.training_problems(checked)
    y_std2 = float(scale["y_std"]) ** 2
    mask = mask_of(model).copy()
    theta = np.where(mask, model.theta_, 0.0)
    D = np.full(theta.size, float(model.weight_decay))

    def score(th: np.ndarray, mk: np.ndarray, e: np.ndarray) -> dict[str, Any]:
        model.set_weights(th, scale, mk)
        mse = float(e @ e) / e.size * y_std2
        row = {"weights": int(mk.sum()), "mse": mse, "fpe": fpe(mse, e.size, int(mk.sum()))}
        if held is not None:
            sse, n = _free_run_sse(model, held, skip)
            row.update(heldout_sse=sse, n_held=n, heldout_rmse=float(np.sqrt(sse / max(n, 1))))
        return row

    by = "heldout_rmse" if held is not None else "fpe"
    oe.forget_reference()
    e, cache = oe.residuals(theta)
    M = e.size
    trace = [score(theta, mask, e)]
    best = (trace[0][by], theta.copy(), mask.copy(), 0)
    removed: list[int] = []
    limit = np.inf if steps is None else steps
    while int(mask.sum()) > min_weights and len(removed) < limit:
        J = oe.jacobian(theta, cache)[:, mask]
        zeta, Hinv = saliencies(theta[mask], J, D[mask], ridge)
        k = int(np.argmin(zeta))
        q = int(np.flatnonzero(mask)[k])
        z = obs_step(theta[mask], Hinv, k)
        mask[q] = False
        problem = MaskedProblem(oe, mask)
        z = np.delete(z, k)
        if retrain_iter > 0 and np.isfinite(problem.residuals(z)[0]).all():
            z = marquardt(problem, z, max_iter=retrain_iter, decay=D[mask]).theta
        theta = problem.full(z)
        e, cache = oe.residuals(theta)
        if not np.all(np.isfinite(e)) or float(e @ e) > stop_ratio * trace[0]["mse"] * (
                e.size / y_std2):
            break
        removed.append(q)
        row = score(theta, mask, e)
        row["removed"], row["saliency"] = q, float(zeta[k])
        trace.append(row)
        if steps is not None or row[by] < best[0]:
            best = (row[by], theta.copy(), mask.copy(), len(removed))
    _, theta, mask, n_removed = best
    e, _ = oe.residuals(theta)
    model.set_weights(theta, scale, mask)
    model.mse_ = float(e @ e) / M * y_std2
    model.p_eff_ = float(mask.sum())
    model.fpe_ = fpe(model.mse_, M, int(mask.sum()))
    return PruneResult(int(mask.sum()), removed[:n_removed], trace,
                       "heldout" if held is not None else "fpe")


def pruning_count(
    fits: Sequence[tuple[NNOE, Fold]], skip: int, retrain_iter: int = 5, stop_ratio: float = 2.0
) -> tuple[int, list[float]]:
    """How many weights to remove, by held-out free-run RMSE pooled over folds.

    Each ``(model, fold)`` is a model fitted on ``fold.train``; it is pruned step by step
    and each step's free run on ``fold.held`` is scored. The count whose pooled RMSE
    (over the folds that reached it; a fold that stopped earlier makes it infinite) is
    lowest wins. Returns the count and the pooled RMSE of every count from 0.
    """
    sse: list[float] = []
    count: list[int] = []
    for model, fold in fits:
        res = obs_prune(model, fold.train, held=fold.held, skip=skip,
                        retrain_iter=retrain_iter, stop_ratio=stop_ratio)
        for k, row in enumerate(res.trace):
            if k == len(sse):
                sse.append(0.0)
                count.append(0)
            sse[k] += row["heldout_sse"]
            count[k] += row["n_held"]
        for k in range(len(res.trace), len(sse)):
            sse[k] = np.inf
    rmse = [float(np.sqrt(s / max(n, 1))) for s, n in zip(sse, count, strict=True)]
    for k in range(1, len(rmse)):  # a count some fold never reached is not a choice
        if count[k] < count[0]:
            rmse[k] = np.inf
    return int(np.argmin(rmse)), rmse


def mask_of(model: NNOE) -> np.ndarray:
    """The model's free-weight mask (all True for a network never pruned)."""
    mask = getattr(model, "mask_", None)
    return np.ones(model.n_params, dtype=bool) if mask is None else np.asarray(mask, dtype=bool)


def retrain(model: NNOE, segments: Sequence[Segment], max_iter: int = 50) -> NNOE:
    """Refine a fitted (possibly pruned) model's free weights by OE LM; removed stay zero.

    Raises:
        IdentificationError: an unfitted model or bad records.
    """
    model.check_fitted()
    oe, _, scale = model.training_problems(model.check_segments(segments))
    mask = mask_of(model)
    problem = MaskedProblem(oe, mask)
    result = marquardt(problem, model.theta_[mask], max_iter=max_iter,
                       decay=float(model.weight_decay))
    model.set_weights(problem.full(result.theta), scale, mask)
    M = result.residuals.size
    model.mse_ = result.sse / M * float(scale["y_std"]) ** 2
    model.fpe_ = fpe(model.mse_, M, int(mask.sum()))
    return model
