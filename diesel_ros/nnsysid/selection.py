"""Structure selection by Final Prediction Error, the paper's Figure 2.

For each candidate regressor structure (na, nb, nk) the network is trained with a given
hidden-unit count "chosen large enough" and its FPE computed; the structure of minimum
FPE is kept. At that structure the hidden-unit count is swept and the count of minimum
FPE kept. Both tables are returned, JSON-ready, for the report.

Several outputs can be selected at once (:func:`select_structures`): all their order
candidates share one pool of workers, then all their hidden sweeps, so two cores stay
busy even when one output has few candidates.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..progress import Report, expect
from .blas import on_one_blas_thread
from .errors import IdentificationError
from .nnoe import NNOE, check_structure
from .parallel import FitJob, FitOutcome, FitPool
from .settings import TrainingSettings

Structure = tuple[int, tuple[int, ...], tuple[int, ...]]


def as_structure(candidate: Any) -> Structure:
    """Normalise ``(na, nb, nk)`` (lists or tuples) and check it describes a model."""
    try:
        na, nb, nk = candidate
        structure = (int(na), tuple(int(b) for b in nb), tuple(int(k) for k in nk))
    except (TypeError, ValueError) as exc:
        raise IdentificationError(
            f"a structure candidate must be (na, nb, nk) with nb, nk sequences: {candidate!r}"
        ) from exc
    check_structure(structure[0], structure[1], structure[2], 1)
    return structure


@dataclass(frozen=True)
class FitSettings(TrainingSettings):
    """Training settings shared by every fit of a selection (fields: :mod:`.settings`)."""

    def model(self, structure: Structure, hidden: int) -> NNOE:
        """An unfitted NNOE of ``structure`` and ``hidden`` units, trained these ways."""
        na, nb, nk = structure
        return NNOE(na, list(nb), list(nk), int(hidden), self.weight_decay, self.seed,
                    restarts=self.restarts, narx_iter=self.narx_iter, rel_tol=self.rel_tol)


@dataclass
class SelectionProblem:
    """One output to select a structure for: its data and the search space."""

    u: np.ndarray
    y: np.ndarray
    candidates: Sequence[Any]
    hidden_for_order: int
    hidden_candidates: Sequence[int]


@dataclass
class StructureSelection:
    """Result of the two-stage selection; ``model`` is trained at the chosen structure."""

    order_table: list[dict[str, Any]]
    hidden_table: list[dict[str, Any]]
    na: int
    nb: list[int]
    nk: list[int]
    hidden: int
    model: NNOE = field(repr=False)

    @property
    def fpe(self) -> float:
        """FPE of the selected model."""
        return self.model.fpe

    def to_dict(self) -> dict[str, Any]:
        """Both tables and the choice, serialisable to JSON."""
        return {
            "order": self.order_table,
            "hidden": self.hidden_table,
            "selected": {"na": self.na, "nb": self.nb, "nk": self.nk, "hidden": self.hidden},
        }


def _row(structure: Structure, hidden: int, outcome: FitOutcome) -> dict[str, Any]:
    na, nb, nk = structure
    row: dict[str, Any] = {"na": na, "nb": list(nb), "nk": list(nk), "hidden": hidden}
    m = outcome.model
    if m is None:
        row.update(fpe=None, error=outcome.error)
        return row
    row.update(
        n_params=m.n_params,
        p_eff=round(m.p_eff_, 3),
        mse=m.mse_,
        fpe=m.fpe_ if math.isfinite(m.fpe_) else None,
        iterations=m.n_iter_,
        stop=m.stop_reason_,
        seconds=round(m.fit_seconds_, 3),
    )
    return row


def _best(rows: list[dict[str, Any]]) -> int:
    """Index of the minimum-FPE row (first one on ties); error if every fit failed."""
    scored = [(r["fpe"], i) for i, r in enumerate(rows) if r.get("fpe") is not None]
    if not scored:
        errors = "; ".join(str(r.get("error")) for r in rows)
        raise IdentificationError(f"every candidate fit failed: {errors}")
    return min(scored)[1]


def _label(structure: Structure) -> str:
    na, nb, nk = structure
    return f"na={na} nb={list(nb)} nk={list(nk)}"


def _checked_structures(problems: Mapping[str, SelectionProblem]) -> dict[str, list[Structure]]:
    """Every search space normalised and checked, and the data checked, before any fit.

    The problems' ``u`` and ``y`` are replaced by their checked float arrays.
    """
    structures: dict[str, list[Structure]] = {}
    for name, prob in problems.items():
        if not prob.candidates:
            raise IdentificationError(f"{name}: no structure candidates given")
        if not prob.hidden_candidates:
            raise IdentificationError(f"{name}: no hidden-unit candidates given")
        if any(int(h) != h or h < 1 for h in [*prob.hidden_candidates, prob.hidden_for_order]):
            raise IdentificationError(f"{name}: hidden-unit counts must be positive integers")
        structures[name] = [as_structure(c) for c in prob.candidates]
        probe = NNOE(*structures[name][0], hidden=1)
        prob.u = probe.check_inputs(prob.u, f"{name}: u")
        prob.y = probe.check_output(prob.y, prob.u.shape[0], f"{name}: y")
    return structures


@dataclass
class _Stage:
    """One stage of Figure 2 for one output: the fits it made, in candidate order."""

    rows: list[dict[str, Any]]
    models: list[NNOE | None]

    def best(self) -> int:
        """Index of the minimum-FPE fit."""
        return _best(self.rows)


class _Fitter:
    """Builds the fits of a selection and reports each one as it ends."""

    def __init__(
        self, problems: Mapping[str, SelectionProblem], settings: FitSettings, say: Report
    ) -> None:
        self.problems, self.settings, self.say = problems, settings, say

    def job(self, name: str, structure: Structure, hidden: int, stage: str) -> FitJob:
        """One fit of output ``name``; the tag carries what the report needs."""
        prob, st = self.problems[name], self.settings
        return FitJob(prob.u, prob.y, st.model(structure, hidden), st.max_iter,
                      tag=(stage, name, structure, int(hidden)))

    def run(self, pool: FitPool, jobs: list[FitJob]) -> Iterator[FitOutcome]:
        """The outcomes of ``jobs``, in job order, with one progress line per fit."""
        done = [0]
        expect(self.say, len(jobs), "fits")

        def on_done(outcome: FitOutcome) -> None:
            done[0] += 1
            stage, name, structure, hidden = outcome.tag
            result = f"FPE {outcome.model.fpe_:.4g}" if outcome.model else outcome.error
            self.say(
                f"{name}: {stage} {_label(structure)} hidden={hidden}: {result} "
                f"({done[0]}/{len(jobs)})"
            )

        return iter(pool.map(jobs, on_done))


def _order_stage(
    fitter: _Fitter, structures: Mapping[str, list[Structure]], pool: FitPool
) -> dict[str, _Stage]:
    """Stage 1: every regressor structure at the generous hidden count."""
    problems = fitter.problems
    jobs = [
        fitter.job(name, s, problems[name].hidden_for_order, "order")
        for name in problems
        for s in structures[name]
    ]
    outcomes = fitter.run(pool, jobs)
    stages: dict[str, _Stage] = {}
    for name, prob in problems.items():
        stage = stages[name] = _Stage([], [])
        for s in structures[name]:
            outcome = next(outcomes)
            stage.rows.append(_row(s, prob.hidden_for_order, outcome))
            stage.models.append(outcome.model)
    return stages


def _hidden_stage(
    fitter: _Fitter,
    chosen: Mapping[str, Structure],
    reused: Mapping[str, NNOE | None],
    pool: FitPool,
) -> dict[str, _Stage]:
    """Stage 2: the hidden-unit counts at each chosen structure.

    The stage-1 fit is reused where the generous count is itself a candidate (same job,
    same seed: the same model).
    """
    problems = fitter.problems
    jobs = [
        fitter.job(name, chosen[name], h, "hidden")
        for name, prob in problems.items()
        for h in prob.hidden_candidates
        if int(h) != prob.hidden_for_order
    ]
    fresh = fitter.run(pool, jobs)
    stages: dict[str, _Stage] = {}
    for name, prob in problems.items():
        stage = stages[name] = _Stage([], [])
        for h in prob.hidden_candidates:
            if int(h) == prob.hidden_for_order:
                outcome = FitOutcome(None, reused[name])
            else:
                outcome = next(fresh)
            stage.rows.append(_row(chosen[name], int(h), outcome))
            stage.models.append(outcome.model)
    return stages


@on_one_blas_thread
def select_structures(
    problems: Mapping[str, SelectionProblem],
    settings: FitSettings,
    pool: FitPool,
    progress: Report | None = None,
) -> dict[str, StructureSelection]:
    """Figure 2 for several outputs at once (see the module docstring).

    Args:
        problems: per output, its data and search space (``u``, ``y`` are replaced by
            their checked arrays).
        settings: training settings of every fit.
        pool: the workers; the order fits of all outputs share it, then the hidden fits.
        progress: called with a one-line message after each fit.

    Returns:
        Per output, both tables and the model trained at the chosen structure.

    Raises:
        IdentificationError: an empty or invalid search space, bad data, or every fit of
            a stage failed.
    """
    fitter = _Fitter(problems, settings, progress or (lambda _msg: None))
    structures = _checked_structures(problems)
    order = _order_stage(fitter, structures, pool)
    best = {name: stage.best() for name, stage in order.items()}
    chosen = {name: structures[name][best[name]] for name in problems}
    reused = {name: order[name].models[best[name]] for name in problems}
    hidden = _hidden_stage(fitter, chosen, reused, pool)
    result: dict[str, StructureSelection] = {}
    for name, stage in hidden.items():
        i = stage.best()
        model = stage.models[i]
        assert model is not None
        na, nb, nk = chosen[name]
        hidden_units = int(stage.rows[i]["hidden"])
        result[name] = StructureSelection(
            order[name].rows, stage.rows, na, list(nb), list(nk), hidden_units, model
        )
    return result


def select_structure(
    u: np.ndarray,
    y: np.ndarray,
    candidates: Sequence[Any],
    hidden_for_order: int,
    hidden_candidates: Sequence[int],
    *,
    weight_decay: float = 0.0,
    restarts: int = 1,
    max_iter: int = 100,
    seed: int = 0,
    n_workers: int = 2,
    progress: Report | None = None,
    name: str = "y",
) -> StructureSelection:
    """Select (na, nb, nk) and then the hidden-unit count by minimum FPE (Figure 2).

    Args:
        u: inputs (N x n_u), as for :meth:`NNOE.fit`.
        y: output (N,).
        candidates: structures ``(na, nb, nk)`` to compare.
        hidden_for_order: hidden units while comparing structures ("large enough").
        hidden_candidates: hidden-unit counts swept at the chosen structure.
        weight_decay: weight decay of every fit.
        restarts: random starts per fit.
        max_iter: LM iterations per start.
        seed: seed of every fit (the same for all candidates: the result is reproducible).
        n_workers: processes to use (1 runs in this process).
        progress: called with a one-line message after each fit.
        name: output name used in progress messages.
    """
    problem = SelectionProblem(
        np.asarray(u, dtype=float),
        np.asarray(y, dtype=float),
        candidates,
        int(hidden_for_order),
        [int(h) for h in hidden_candidates],
    )
    settings = FitSettings(
        weight_decay=weight_decay, restarts=restarts, max_iter=max_iter, seed=seed
    )
    with FitPool(n_workers) as pool:
        return select_structures({name: problem}, settings, pool, progress)[name]
