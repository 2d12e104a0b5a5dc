"""NNOE model selection by free-run error on held-out data, for records of any system.

FPE judges a candidate by its training error plus a parameter-count penalty; on a short
record a large network fits the noise and FPE's penalty does not see it. Here every
candidate is trained on part of the data and judged by its free-run (simulation) RMSE
on data it has not seen (:func:`~.segments.make_folds`: the time-ordered tail of a single
record, or cross-validation over records), the quantity the final model is used for.

The search runs in stages, each keeping the best of the previous one:

1. the delay of each input, by the held-out free-run error of linear ARX models
   (milliseconds each, so a wide range of delays is cheap);
2. the orders (na, nb) of the NNOE at a generous hidden-unit count;
3. the hidden-unit count;
4. the weight decay, alpha = c * e'e of the chosen decay-free fit (normalised units), so
   the same c means the same balance of fit and decay on records of any length and
   noise level (c = 0.01: the decay term of unit weights is a hundredth of the error).

On short records (at most ``joint_below`` samples in all, where a fit takes a fraction
of a second) stages 2 and 3 are one joint grid of orders and hidden-unit counts instead:
a generous hidden count in stage 2 overfits a short record and then favours the orders
that overfit most.

At each stage the smallest model (fewest parameters) within ``tolerance`` of the lowest
held-out RMSE wins: a larger network must earn its parameters on unseen data. The FPE of
each candidate on its training part is reported beside the held-out RMSE. The chosen
structure is trained again on all the data, by the same procedure (iterations, restarts)
the held-out data judged: training longer than that is not what was validated, and on
the shipped opacity record 200 iterations and 2 restarts gave a model that fits its
training data (FIT 91 %) and diverges on the validation record (FIT -294 %, measured),
where 100 iterations and 1 restart give 90.7 %.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np

from ..progress import Report
from .blas import on_one_blas_thread
from .errors import IdentificationError
from .nnoe import NNOE
from .problems import input_regressors, output_lags
from .segments import Fold, Segment, make_folds, scaling


@dataclass(frozen=True)
class SearchSpace:
    """Candidates and training settings of :func:`select_nnoe`.

    ``na``, ``nb``, ``nk``, ``hidden`` fix that part of the structure (a user who knows
    the system); None lets the search choose it. ``decays`` are the c of the module
    docstring.
    """

    orders: tuple[tuple[int, int], ...] = ((1, 1), (2, 1), (2, 2), (3, 2), (3, 3))
    max_delay: int = 10
    hidden_for_order: int = 6
    hidden_candidates: tuple[int, ...] = (2, 4, 6, 10)
    decays: tuple[float, ...] = (0.0, 1e-3, 1e-2, 1e-1)
    max_iter: int = 100
    final_max_iter: int = 100
    restarts: int = 1
    final_restarts: int = 1
    tolerance: float = 0.01
    joint_below: int = 5000
    tail: float = 0.25
    seed: int = 0
    na: int | None = None
    nb: int | None = None
    nk: int | None = None
    hidden: int | None = None


@dataclass
class Selection:
    """The trained model, the held-out score of its structure and every candidate's row."""

    model: NNOE
    heldout_rmse: float
    table: list[dict[str, Any]] = field(default_factory=list)
    delays: list[dict[str, Any]] = field(default_factory=list)
    seconds: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        """The report: choice, held-out RMSE, FPE of the final fit, both tables."""
        m = self.model
        return {
            "selected": m.structure(),
            "heldout_rmse": self.heldout_rmse,
            "train_mse": m.mse_,
            "fpe": m.fpe_,
            "n_params": m.n_params,
            "candidates": self.table,
            "delays": self.delays,
            "seconds": round(self.seconds, 2),
        }


@dataclass(frozen=True)
class _Candidate:
    na: int
    nb: tuple[int, ...]
    nk: tuple[int, ...]
    hidden: int
    decay: float

    def model(self, space: SearchSpace, n_residuals: int, final: bool = False) -> NNOE:
        return NNOE(
            self.na, self.nb, self.nk, self.hidden, weight_decay=self.decay * n_residuals,
            seed=space.seed, restarts=space.final_restarts if final else space.restarts,
        )


def _residual_count(segments: Sequence[Segment], lag: int) -> int:
    return sum(max(len(y) - lag, 0) for _, y in segments)


def _score(
    cand: _Candidate, folds: Sequence[Fold], space: SearchSpace, skip: int
) -> dict[str, Any]:
    """Train ``cand`` on each fold's training part; free-run RMSE on its held-out part."""
    started = time.perf_counter()
    sse, n, fpes, mse_n = 0.0, 0, [], []
    for fold in folds:
        probe = cand.model(space, 1)
        model = cand.model(space, _residual_count(fold.train, probe.max_lag))
        model.fit_segments(fold.train, space.max_iter)
        e = free_run_errors(model, fold.held, skip)
        sse, n = sse + float(e @ e), n + e.size
        fpes.append(model.fpe_)
        mse_n.append(model.mse_ / float(model.scaling_["y_std"]) ** 2)
    if n == 0:
        raise IdentificationError("the held-out data is shorter than the model's lags")
    return {
        **asdict(cand), "n_params": probe.n_params,
        "heldout_rmse": float(np.sqrt(sse / n)), "fpe": float(np.mean(fpes)),
        "train_mse_normalised": float(np.mean(mse_n)),
        "seconds": round(time.perf_counter() - started, 2),
    }


def _pick(rows: list[dict[str, Any]], tolerance: float) -> dict[str, Any]:
    """The smallest model within ``tolerance`` of the lowest held-out RMSE."""
    best = min(r["heldout_rmse"] for r in rows)
    close = [r for r in rows if r["heldout_rmse"] <= best * (1.0 + tolerance)]
    return min(close, key=lambda r: (r["n_params"], r["heldout_rmse"]))


class _Stages:
    """Scores candidates stage by stage, remembering every row for the report."""

    def __init__(self, folds: list[Fold], space: SearchSpace, skip: int, say: Report) -> None:
        self.folds, self.space, self.skip, self.say = folds, space, skip, say
        self.table: list[dict[str, Any]] = []
        self.done: dict[_Candidate, dict[str, Any]] = {}

    def run(self, stage: str, cands: list[_Candidate]) -> _Candidate:
        rows = []
        for cand in dict.fromkeys(cands):
            if cand not in self.done:
                row = {"stage": stage, **_score(cand, self.folds, self.space, self.skip)}
                self.done[cand] = row
                self.table.append(row)
                self.say(
                    f"nnoe {stage}: na={cand.na} nb={list(cand.nb)} nk={list(cand.nk)} "
                    f"hidden={cand.hidden} decay={cand.decay:g}: held-out RMSE "
                    f"{row['heldout_rmse']:.4g} (FPE {row['fpe']:.4g}, {row['seconds']} s)"
                )
            rows.append(self.done[cand])
        chosen = _pick(rows, self.space.tolerance)
        return _Candidate(chosen["na"], tuple(chosen["nb"]), tuple(chosen["nk"]),
                          chosen["hidden"], chosen["decay"])


@on_one_blas_thread
def select_nnoe(
    segments: Sequence[Segment], space: SearchSpace | None = None, progress: Report | None = None
) -> Selection:
    """Choose and train an NNOE for ``segments`` by held-out free-run error (module doc).

    Args:
        segments: the records ``(u (N x n_u), y (N,))``; several are separate experiments.
        space: candidates and settings (default :class:`SearchSpace`).
        progress: called with one line per candidate trained.

    Raises:
        IdentificationError: records too short for the candidates, or bad data.
    """
    return _select(segments, space or SearchSpace(), progress or (lambda _msg: None))


def _select(segments: Sequence[Segment], space: SearchSpace, say: Report) -> Selection:
    """:func:`select_nnoe` with its defaults resolved."""
    started = time.perf_counter()
    folds = make_folds(segments, space.tail)
    n_u = segments[0][0].shape[1]
    skip = max_candidate_lag(space, n_u)
    delays, delay_rows = _delays(folds, space, n_u, skip)
    stages = _Stages(folds, space, skip, say)
    best = _structure(stages, space, delays, sum(len(y) for _, y in segments))
    mse_n = stages.done[best]["train_mse_normalised"]
    best = stages.run("decay", [replace(best, decay=c * mse_n) for c in space.decays])
    heldout = stages.done[best]["heldout_rmse"]
    say(f"nnoe: training na={best.na} nb={list(best.nb)} nk={list(best.nk)} "
        f"hidden={best.hidden} decay={best.decay:g} on all the data")
    probe = best.model(space, 1, final=True)
    final = best.model(space, _residual_count(segments, probe.max_lag), final=True)
    final.fit_segments(segments, space.final_max_iter)
    return Selection(final, heldout, stages.table, delay_rows, time.perf_counter() - started)


def _structure(stages: _Stages, space: SearchSpace, delays: tuple[int, ...], n: int) -> _Candidate:
    """Orders and hidden units: one joint grid on short records, else two stages."""
    n_u = len(delays)
    hidden = [space.hidden] if space.hidden is not None else list(space.hidden_candidates)
    orders = _orders(space)
    if n <= space.joint_below:
        return stages.run("structure", [_Candidate(na, (nb,) * n_u, delays, h, 0.0)
                                        for na, nb in orders for h in hidden])
    first = space.hidden if space.hidden is not None else space.hidden_for_order
    best = stages.run("order", [_Candidate(na, (nb,) * n_u, delays, first, 0.0)
                                for na, nb in orders])
    return stages.run("hidden", [replace(best, hidden=h) for h in hidden])


def _orders(space: SearchSpace) -> list[tuple[int, int]]:
    """The (na, nb) candidates, with the user's fixed parts imposed."""
    orders = [(space.na if space.na is not None else na, space.nb if space.nb is not None else nb)
              for na, nb in space.orders]
    return list(dict.fromkeys(orders))


def free_run_errors(model: NNOE, held: Sequence[Segment], skip: int) -> np.ndarray:
    """Free-run errors of ``model`` on records it did not see, from their first outputs.

    Each record starts from its first ``skip >= max_lag`` measured outputs and its errors
    after them count, so candidates of different lags are judged on the same samples.
    """
    errors = []
    for u, y in held:
        start = max(skip, model.max_lag)
        if len(y) <= start:
            continue
        yhat = model.simulate(u, y[:start])
        errors.append(y[start:] - yhat[start:])
    return np.concatenate(errors) if errors else np.empty(0)


def max_candidate_lag(space: SearchSpace, n_u: int) -> int:
    """The largest lag of any candidate: held-out errors count only after it."""
    nk = space.nk if space.nk is not None else space.max_delay
    return max(max(na, nk + nb - 1) for na, nb in _orders(space))


# ----------------------------------------------------------------------- delays, linear
def _delays(
    folds: Sequence[Fold], space: SearchSpace, n_u: int, skip: int
) -> tuple[tuple[int, ...], list[dict[str, Any]]]:
    """Each input's delay: the one whose linear ARX(2, 2) model free-runs best on held-out data."""
    if space.nk is not None:
        return (int(space.nk),) * n_u, []
    nk = [1] * n_u
    rows = []
    for i in range(n_u):
        scores = {}
        for d in range(space.max_delay + 1):
            trial = [*nk[:i], d, *nk[i + 1 :]]
            scores[d] = _linear_heldout(folds, trial, skip)
            rows.append({"input": i, "nk": d, "heldout_rmse": scores[d]})
        nk[i] = min(scores, key=lambda d: (scores[d], d))
    return tuple(nk), rows


def _linear_heldout(folds: Sequence[Fold], nk: Sequence[int], skip: int, na: int = 2) -> float:
    """Held-out free-run RMSE (normalised) of an ARX(na, 2) least-squares fit."""
    nb = [2] * len(nk)
    lag = max(na, *(k + b - 1 for k, b in zip(nk, nb, strict=True)))
    sse, n = 0.0, 0
    for fold in folds:
        sc = scaling(fold.train)
        mu, su = sc["u_mean"], sc["u_std"]
        my, sy = float(sc["y_mean"]), float(sc["y_std"])
        X, t = [], []
        for u, y in fold.train:
            if len(y) <= lag:
                continue
            un, yn = (u - mu) / su, (y - my) / sy
            X.append(np.hstack([output_lags(yn, lag, na), input_regressors(un, lag, nb, nk, 0),
                                np.ones((len(y) - lag, 1))]))
            t.append(yn[lag:])
        if not X:
            return float("inf")
        coef = np.linalg.lstsq(np.vstack(X), np.concatenate(t), rcond=None)[0]
        for u, y in fold.held:
            start = max(skip, lag)
            if len(y) <= start:
                continue
            un, yn = (u - mu) / su, (y - my) / sy
            c = input_regressors(un, start, nb, nk, 0) @ coef[na:-1] + coef[-1]
            den = np.concatenate([[1.0], -coef[:na]])
            from scipy.signal import lfilter, lfiltic  # here: seconds of import for a node

            zi = lfiltic([1.0], den, yn[start - 1 :: -1][:na])
            sim = lfilter([1.0], den, c, zi=zi)[0]
            e = yn[start:] - sim
            sse, n = sse + float(e @ e), n + e.size
    rmse = float(np.sqrt(sse / n)) if n else float("inf")
    return rmse if np.isfinite(rmse) else float("inf")
