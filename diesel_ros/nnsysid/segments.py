"""Several separate records as one output-error problem, and held-out splits of them.

Each record (segment) starts its own simulation from its own first ``max_lag`` measured
outputs, so no regressor reaches across from one record into the next: the output-error
problem of several segments stacks their residuals and Jacobians, the NARX start stacks
their regressor rows, and the normalisation is computed once, over all of them together
(:func:`scaling`). A single record is the case of one segment: ``NNOE.fit`` and
``NNOE.fit_segments`` build their problems here alike.

:func:`make_folds` gives the held-out splits model selection judges candidates on: a
time-ordered tail of a single record (the model never sees the future it is judged on),
or, with several records, cross-validation over records.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .errors import IdentificationError
from .problems import NarxProblem, OutputErrorProblem, input_regressors, max_lag, output_lags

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

    def fork(self) -> SegmentsProblem:
        """The same records (data shared) with no last accepted point in any of them."""
        return SegmentsProblem([part.fork() for part in self.parts])

    def residuals(self, theta: np.ndarray) -> tuple[np.ndarray, Any]:
        """Every record's simulation errors, one after the other."""
        pairs = [p.residuals(theta) for p in self.parts]
        return np.concatenate([e for e, _ in pairs]), [c for _, c in pairs]

    def jacobian(self, theta: np.ndarray, cache: Any) -> np.ndarray:
        """Every record's sensitivities, stacked in the residuals' order."""
        return np.vstack([p.jacobian(theta, c) for p, c in zip(self.parts, cache, strict=True)])


def scaling(segments: Sequence[Segment]) -> dict[str, np.ndarray]:
    """Mean and standard deviation of every signal over all records together.

    A constant signal gets a unit scale: it carries no information, and dividing by zero
    would turn it into NaN.
    """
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


def training_problems(
    segments: Sequence[Segment],
    scale: dict[str, np.ndarray],
    na: int,
    nb: Sequence[int],
    nk: Sequence[int],
    hidden: int,
) -> tuple[OutputErrorProblem | SegmentsProblem, NarxProblem]:
    """The output-error problem and the NARX start of one structure over every record.

    ``segments`` are checked records, each longer than the structure's ``max_lag``; one
    record gives its :class:`OutputErrorProblem` itself, not a stack of one.
    """
    L = max_lag(na, nb, nk)
    oe_parts, narx_rows, narx_target = [], [], []
    for u, y in segments:
        un = (u - scale["u_mean"]) / scale["u_std"]
        yn = (y - float(scale["y_mean"])) / float(scale["y_std"])
        Xu = input_regressors(un, L, nb, nk, 0)
        oe_parts.append(OutputErrorProblem(Xu, yn[L:], yn[L - na : L], na, hidden,
                                           compiled=True))
        narx_rows.append(np.hstack([output_lags(yn, L, na), Xu]))
        narx_target.append(yn[L:])
    narx = NarxProblem(np.vstack(narx_rows), np.concatenate(narx_target), hidden)
    oe = oe_parts[0] if len(oe_parts) == 1 else SegmentsProblem(oe_parts)
    return oe, narx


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
