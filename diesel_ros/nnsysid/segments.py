"""An NNOE fitted and simulated on several separate records, and held-out splits of them.

Each record (segment) starts its own simulation from its own first ``max_lag`` measured
outputs, so no regressor reaches across from one record into the next: the output-error
problem of several segments stacks their residuals and Jacobians, the NARX start stacks
their regressor rows, and the normalisation is computed over all of them together.

:func:`make_folds` gives the held-out splits model selection judges candidates on: a
time-ordered tail of a single record (the model never sees the future it is judged on),
or, with several records, cross-validation over records.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .errors import IdentificationError
from .marquardt import MarquardtResult
from .nnoe import NNOE
from .problems import NarxProblem, OutputErrorProblem, input_regressors, output_lags

#: One record: inputs (N x n_u) and output (N,).
Segment = tuple[np.ndarray, np.ndarray]


class SegmentsProblem:
    """The output-error problem of several records: residuals and Jacobians stacked."""

    def __init__(self, parts: Sequence[OutputErrorProblem]) -> None:
        self.parts = list(parts)
        self.target = np.concatenate([p.target for p in self.parts])

    def forget_reference(self) -> None:
        """Drop every part's last accepted point (a new start is not near it)."""
        for part in self.parts:
            part.forget_reference()

    def residuals(self, theta: np.ndarray) -> tuple[np.ndarray, Any]:
        """Every record's simulation errors, one after the other."""
        pairs = [p.residuals(theta) for p in self.parts]
        return np.concatenate([e for e, _ in pairs]), [c for _, c in pairs]

    def jacobian(self, theta: np.ndarray, cache: Any) -> np.ndarray:
        """Every record's sensitivities, stacked in the residuals' order."""
        return np.vstack([p.jacobian(theta, c) for p, c in zip(self.parts, cache, strict=True)])


def _scaling(segments: Sequence[Segment]) -> dict[str, np.ndarray]:
    """Mean and standard deviation of every signal over all records together."""
    u = np.vstack([s[0] for s in segments])
    y = np.concatenate([s[1] for s in segments])
    u_std = u.std(axis=0)
    y_std = float(y.std())
    return {
        "u_mean": u.mean(axis=0),
        "u_std": np.where(u_std > 0, u_std, 1.0),
        "y_mean": np.array(float(y.mean())),
        "y_std": np.array(y_std if y_std > 0 else 1.0),
    }


def _problems(
    model: NNOE, segments: Sequence[Segment], scaling: dict[str, np.ndarray]
) -> tuple[SegmentsProblem, NarxProblem]:
    """The OE problem and the NARX start of ``model`` over every record."""
    L, na = model.max_lag, model.na
    oe_parts, narx_rows, narx_target = [], [], []
    for u, y in segments:
        un = (u - scaling["u_mean"]) / scaling["u_std"]
        yn = (y - float(scaling["y_mean"])) / float(scaling["y_std"])
        Xu = input_regressors(un, L, model.nb, model.nk, 0)
        oe_parts.append(OutputErrorProblem(Xu, yn[L:], yn[L - na : L], na, model.hidden))
        narx_rows.append(np.hstack([output_lags(yn, L, na), Xu]))
        narx_target.append(yn[L:])
    narx = NarxProblem(np.vstack(narx_rows), np.concatenate(narx_target), model.hidden)
    return SegmentsProblem(oe_parts), narx


def check_segments(model: NNOE, segments: Sequence[Segment]) -> list[Segment]:
    """Checked float arrays of every record; each must be longer than the model's lags."""
    checked = []
    for i, (u, y) in enumerate(segments):
        u = model._as_inputs(u, f"record {i + 1}: u")
        y = model._as_output(y, u.shape[0], f"record {i + 1}: y")
        if u.shape[0] <= model.max_lag:
            raise IdentificationError(
                f"record {i + 1} has {u.shape[0]} samples, the structure needs more than "
                f"max_lag = {model.max_lag}"
            )
        checked.append((u, y))
    if not checked:
        raise IdentificationError("no records to fit")
    return checked


def fit_segments(model: NNOE, segments: Sequence[Segment], max_iter: int = 200) -> NNOE:
    """:meth:`NNOE.fit` over several records (see the module docstring); returns ``model``.

    Raises:
        IdentificationError: bad data, a record too short for the structure, or fewer
            residuals than parameters.
    """
    started = time.perf_counter()
    checked = check_segments(model, segments)
    M = sum(y.shape[0] - model.max_lag for _, y in checked)
    if model.n_params >= M:
        raise IdentificationError(
            f"too little data: {M} residuals for {model.n_params} parameters (record longer "
            f"or choose a smaller structure)"
        )
    scaling = _scaling(checked)
    oe, narx = _problems(model, checked, scaling)
    best: MarquardtResult | None = None
    runs = []
    for r in range(model.restarts):
        result, run = model._restart(r, oe, narx, max_iter, float(scaling["y_std"]))  # type: ignore[arg-type]
        runs.append(run)
        if best is None or result.criterion < best.criterion:
            best = result
    assert best is not None
    model._keep(best, scaling, M)
    model.restarts_ = runs
    model.fit_seconds_ = time.perf_counter() - started
    return model


@dataclass(frozen=True)
class Fold:
    """Records to train on and records to judge the trained model on, by free run."""

    train: list[Segment]
    held: list[Segment]


def make_folds(segments: Sequence[Segment], tail: float = 0.25, max_folds: int = 4) -> list[Fold]:
    """Held-out splits: the last ``tail`` of a single record, else folds over records.

    With k records, they are dealt in order into ``min(k, max_folds)`` contiguous groups
    and each group is held out once (leave-one-out for up to ``max_folds`` records).
    """
    if not 0 < tail < 1:
        raise IdentificationError(f"the held-out fraction must be in (0, 1), got {tail}")
    if len(segments) == 1:
        u, y = segments[0]
        cut = round(len(y) * (1.0 - tail))
        return [Fold([(u[:cut], y[:cut])], [(u[cut:], y[cut:])])]
    groups = np.array_split(np.arange(len(segments)), min(len(segments), max_folds))
    folds = []
    for group in groups:
        held = [segments[i] for i in group]
        train = [s for i, s in enumerate(segments) if i not in set(group.tolist())]
        folds.append(Fold(train, held))
    return folds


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
