"""NNOE model selection by free-run error on held-out data, for records of any system.

FPE judges a candidate by its training error plus a parameter-count penalty; on a short
record a large network fits the noise and FPE's penalty does not see it. Here every
candidate is trained on part of the data and judged by its free-run (simulation) RMSE
on data it has not seen (:func:`~.segments.make_folds`: the time-ordered tail of a single
record, or cross-validation over records), the quantity the final model is used for.

The search runs in stages, each keeping the best of the previous one:

1. the delay of each input, by the held-out one-step prediction error of linear ARX
   models (milliseconds each, so a wide range of delays is cheap; :func:`_delays` says
   why not their free run; with several inputs a second sweep revisits each delay with
   the others' choices);
2. the orders (na, nb) of the NNOE at a generous hidden-unit count;
3. the hidden-unit count;
4. beyond the grid, when the pick sits on its edge and the held-out data is long enough
   to tell a real gain from chance (:func:`_extend`);
5. the weight decay, alpha = c * e'e of the chosen decay-free fit (normalised units), so
   the same c means the same balance of fit and decay on records of any length and
   noise level (c = 0.01: the decay term of unit weights is a hundredth of the error);
6. the seed: the chosen structure from further random starts, the lowest held-out RMSE
   kept (a start is a draw: on the Narendra system three seeds of one structure gave
   held-out RMSEs 0.081, 0.081 and 0.077).

On short records (at most ``joint_below`` samples in all, where a fit takes a fraction
of a second) stages 2 and 3 are one joint grid of orders and hidden-unit counts instead:
a generous hidden count in stage 2 overfits a short record and then favours the orders
that overfit most.

At each stage the smallest model (fewest parameters) within ``tolerance`` of the lowest
held-out RMSE wins: a larger network must earn its parameters on unseen data. The FPE of
each candidate on its training part is reported beside the held-out RMSE. With several
folds, a candidate whose RMSE after its first folds is ``abandon`` (1.5) times the best
so far is not trained on the others (it cannot become the pick).

**Budget.** With ``SearchSpace.budget`` (seconds), candidates run cheapest first, and one
is skipped (and listed in the report with the reason) when its estimated cost plus the
final fit's would end past the budget; the first candidate always runs. The final fit
trains the chosen structure on all the data by the procedure the held-out data judged
(the same iterations; training longer is not what was validated: on the shipped opacity
record 200 iterations and 2 restarts gave a model that fits its training data, FIT 91 %,
and diverges on the validation record, FIT -294 %, where 100 iterations and one start
gave 90.7 %, measured), from as many starts as the budget left allows
(:func:`_final_restarts`, at the same 100 iterations), the held-out seed first; the
starts within ``final_ensemble`` of the lowest training criterion are averaged into one
network (:mod:`.ensemble`): starts that fit the record equally well free-run
differently off it, and their mean varies less than any one of them.
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np

from ..progress import Report, expect
from .blas import on_one_blas_thread
from .ensemble import merge_starts
from .errors import IdentificationError
from .nnoe import NNOE
from .problems import input_regressors, output_lags
from .prune import obs_prune, pruning_count
from .segments import Fold, Segment, make_folds, scaling
from .settings import Seeded

#: ``SearchSpace.final_ensemble``'s default: the final network averages the starts of
#: the final fit within 10 % of the lowest training criterion (:mod:`.ensemble`). On the
#: fit-search records (diesel_ros/benchmarks/fit_search.py, search seeds 0 to 4) the test
#: RMSE of the Narendra search went from 0.057-0.073 to 0.049-0.052, Duffing's median
#: from 0.0142 to 0.0113; Wiener-Hammerstein's by under 1 % (seeds 0 to 2); Bouc-Wen kept
#: the very network on 3 of seeds 0 to 3 (its other starts end 30 % and more above the
#: best and are left out) and went from 3.75e-5 to 3.09e-5 on the fourth. Starts that far
#: apart are not equally good fits: averaging them adds the worse one's bias. Not a
#: sharp optimum (median test RMSE over the seeds, with the one-step delays): 0.05 /
#: 0.1 / 0.2 gave 0.068 / 0.049 / 0.051 on Narendra (at 0.05 no start is close enough
#: to average), 0.0106 / 0.0106 / 0.0118 on Duffing, 2.57e-5 on Bouc-Wen for all three.
FINAL_ENSEMBLE = 0.1


@dataclass(frozen=True)
class SearchSpace(Seeded):
    """Candidates, training settings and time budget of :func:`select_nnoe`.

    ``na``, ``nb``, ``nk``, ``hidden`` fix that part of the structure (a user who knows
    the system); None lets the search choose it. ``decays`` are the c of the module
    docstring. ``budget`` is the wall time in seconds the whole selection may use, the
    final fit on all the data included (None: no limit). ``seed_restarts`` is how many
    seeds the chosen structure is tried with (the best on held-out data is kept; ``seed``,
    the shared :class:`~.settings.Seeded` field, is the first), and
    ``final_restarts_max`` the most starts the final fit makes when the budget leaves time
    for them (:func:`_final_restarts`);
    ``abandon`` stops scoring a candidate whose held-out RMSE over its first folds is
    more than that factor above the best so far. ``prune`` applies OBS pruning to the
    chosen network when the budget allows (:func:`_prune_plan`), retraining
    ``prune_retrain_iter`` LM iterations after each removed weight. ``final_ensemble``:
    the final network is the mean of the final fit's starts whose training criterion is
    within that fraction of the lowest (:func:`.ensemble.merge_starts`; 0: the start of
    lowest criterion alone, as ``NNOE.fit`` keeps it; not with ``prune``).
    ``delay_criterion`` ranks the input delays by the linear models' held-out one-step
    ``"prediction"`` error or their free-run ``"simulation"`` error (:func:`_delays`).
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
    na: int | None = None
    nb: int | None = None
    nk: int | None = None
    hidden: int | None = None
    budget: float | None = None
    seed_restarts: int = 3
    final_restarts_max: int = 5
    blocks: int = 3
    abandon: float = 1.5
    prune: bool = False
    prune_retrain_iter: int = 5
    final_ensemble: float = FINAL_ENSEMBLE
    delay_criterion: str = "prediction"

    def check(self) -> None:
        """Refuse settings no search can run with, naming the bad one.

        Raises:
            IdentificationError: an empty candidate list, a non-positive budget, ...
        """
        if not self.orders or not self.hidden_candidates or not self.decays:
            raise IdentificationError("orders, hidden_candidates and decays must not be empty")
        if self.budget is not None and not self.budget > 0:
            raise IdentificationError(f"the budget must be a positive number of seconds, "
                                      f"got {self.budget!r}")
        if self.seed_restarts < 1:
            raise IdentificationError(f"seed_restarts must be >= 1, got {self.seed_restarts}")
        if not self.abandon > 1:
            raise IdentificationError(f"abandon must be a factor above 1, got {self.abandon}")
        if self.blocks < 1:
            raise IdentificationError(f"blocks must be >= 1, got {self.blocks}")
        if not 0 < self.tail < 1:
            raise IdentificationError(f"tail must be between 0 and 1, got {self.tail}")
        if not self.final_ensemble >= 0:
            raise IdentificationError(f"final_ensemble must be >= 0 (0: no averaging), "
                                      f"got {self.final_ensemble}")
        if self.delay_criterion not in DELAY_CRITERIA:
            raise IdentificationError(f"delay_criterion must be one of "
                                      f"{', '.join(DELAY_CRITERIA)}, got {self.delay_criterion!r}")


@dataclass
class Selection:
    """The trained model, the held-out score of its structure and every candidate's row.

    ``skipped`` lists what the budget left out (stage, candidate, why); ``fold_rmse``
    is the chosen candidate's held-out RMSE on each fold (the last one is the split
    ``kind="auto"`` compares the deep model on).
    """

    model: NNOE
    heldout_rmse: float
    table: list[dict[str, Any]] = field(default_factory=list)
    delays: list[dict[str, Any]] = field(default_factory=list)
    seconds: float = 0.0
    skipped: list[dict[str, Any]] = field(default_factory=list)
    fold_rmse: list[float] = field(default_factory=list)
    budget: float | None = None
    pruning: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """The report: choice, held-out RMSE, FPE of the final fit, what was tried and skipped."""
        m = self.model
        return {
            "selected": m.structure(),
            "heldout_rmse": self.heldout_rmse,
            "fold_rmse": self.fold_rmse,
            "train_mse": m.mse_,
            "fpe": m.fpe_,
            "n_params": m.n_params,
            "candidates": self.table,
            "delays": self.delays,
            "skipped": self.skipped,
            "tried": len(self.table),
            "abandoned": sum(1 for r in self.table if r.get("abandoned")),
            "budget": self.budget,
            "seconds": round(self.seconds, 2),
            "pruning": self.pruning,
            "merged_starts": int(getattr(m, "merged_starts_", 1)),
        }


@dataclass(frozen=True)
class _Candidate:
    na: int
    nb: tuple[int, ...]
    nk: tuple[int, ...]
    hidden: int
    decay: float
    seed: int = 0

    def model(self, space: SearchSpace, n_residuals: int, final: bool = False) -> NNOE:
        return NNOE(
            self.na, self.nb, self.nk, self.hidden, weight_decay=self.decay * n_residuals,
            seed=self.seed, restarts=space.final_restarts if final else space.restarts,
        )

    def label(self) -> str:
        return (f"na={self.na} nb={list(self.nb)} nk={list(self.nk)} hidden={self.hidden} "
                f"decay={self.decay:g} seed={self.seed}")


def _residual_count(segments: Sequence[Segment], lag: int) -> int:
    return sum(max(len(y) - lag, 0) for _, y in segments)


def _score(
    cand: _Candidate, folds: Sequence[Fold], space: SearchSpace, skip: int, best: float
) -> dict[str, Any]:
    """Train ``cand`` on each fold's training part; free-run RMSE on its held-out part.

    After each fold but the last, a candidate whose RMSE so far exceeds ``abandon``
    times ``best`` is abandoned: its remaining folds would not make it the choice.
    """
    started = time.perf_counter()
    sse, n, fpes, mse_n, fold_rmse = 0.0, 0, [], [], []
    abandoned = False
    probe = cand.model(space, 1)
    for i, fold in enumerate(folds):
        model = cand.model(space, _residual_count(fold.train, probe.max_lag))
        model.fit_segments(fold.train, space.max_iter)
        e = free_run_errors(model, fold.held, skip)
        if not np.all(np.isfinite(e)):
            e = np.full(max(e.size, 1), np.inf)
        sse, n = sse + float(e @ e), n + e.size
        fold_rmse.append(float(np.sqrt(e @ e / e.size)) if e.size else float("nan"))
        fpes.append(model.fpe_)
        mse_n.append(model.mse_ / float(model.scaling_["y_std"]) ** 2)
        if i < len(folds) - 1 and n and np.sqrt(sse / n) > space.abandon * best:
            abandoned = True
            break
    if n == 0:
        raise IdentificationError("the held-out data is shorter than the model's lags")
    return {
        **asdict(cand), "n_params": probe.n_params,
        "heldout_rmse": float(np.sqrt(sse / n)), "fpe": float(np.mean(fpes)),
        "train_mse_normalised": float(np.mean(mse_n)), "fold_rmse": fold_rmse, "n_held": n,
        "abandoned": abandoned, "seconds": round(time.perf_counter() - started, 3),
    }


def _pick(rows: list[dict[str, Any]], tolerance: float) -> dict[str, Any]:
    """The smallest model within ``tolerance`` of the lowest held-out RMSE (abandoned ones out)."""
    rows = [r for r in rows if not r.get("abandoned")] or rows
    best = min(r["heldout_rmse"] for r in rows)
    close = [r for r in rows if r["heldout_rmse"] <= best * (1.0 + tolerance)]
    return min(close, key=lambda r: (r["n_params"], r["heldout_rmse"]))


def _warm_up(n_u: int) -> None:
    """One tiny NNOE fit, so a process's one-time costs do not enter the cost estimates.

    The first fit of a fresh process also loads the compiled loops from numba's cache,
    the BLAS-thread control and the lazy imports (0.6 to 0.9 s on 2 cores, whatever the
    structure). Counted in that first candidate, they made every later estimate several
    times too large, and a search given a few seconds stopped after a third of them (pH,
    3 s: 1.2 s used, 5 candidates). Here they count against the budget, as all work does,
    but no candidate's rate includes them.
    """
    rng = np.random.default_rng(0)
    u = rng.standard_normal((40, n_u))
    y = np.convolve(u[:, 0], [0.0, 0.5, 0.2])[:40]
    NNOE(na=1, nb=[1] * n_u, nk=[1] * n_u, hidden=2, restarts=1).fit(u, y, max_iter=2)


class _Clock:
    """The budget: time used since the start, and estimates of what a fit will cost.

    A fit's time grows about linearly with the samples and, on the records this search
    sees, less than linearly with the parameter count p (the NARX start, the simulation
    and fixed costs weigh as much as the N x p Jacobian): a candidate is estimated from
    the measured candidate of the nearest p at or below its own, scaled by p and samples
    and by a margin of 1.25, so a skipped candidate is one that would probably not have
    fitted, and the budget is rarely overrun.
    """

    MARGIN = 1.25

    def __init__(self, budget: float | None, started: float) -> None:
        self.budget, self.started = budget, started
        self.seen: dict[int, float] = {}  # p -> seconds per sample, the largest measured

    def elapsed(self) -> float:
        return time.perf_counter() - self.started

    def learn(self, seconds: float, n_params: int, n_samples: int) -> None:
        rate = seconds / max(n_samples, 1)
        self.seen[n_params] = max(self.seen.get(n_params, 0.0), rate)

    def cost(self, n_params: int, n_samples: int) -> float:
        """Estimated seconds of fits over ``n_samples`` samples of a p-parameter model."""
        if not self.seen:
            return 0.0
        below = [q for q in self.seen if q <= n_params]
        q = max(below) if below else min(self.seen)
        return self.MARGIN * self.seen[q] * max(n_params / q, 1.0) * n_samples

    def allows(self, seconds: float) -> bool:
        """Whether ``seconds`` more work still ends within the budget."""
        return self.budget is None or self.elapsed() + seconds <= self.budget


class _Stages:
    """Scores candidates stage by stage within the budget, remembering every row."""

    def __init__(self, folds: list[Fold], space: SearchSpace, skip: int, say: Report,
                 clock: _Clock, n_all: int) -> None:
        self.folds, self.space, self.skip, self.say = folds, space, skip, say
        self.clock, self.n_all = clock, n_all
        self.n_train = sum(len(y) for f in folds for _, y in f.train)  # all folds' fits
        self.table: list[dict[str, Any]] = []
        self.skipped: list[dict[str, Any]] = []
        self.done: dict[_Candidate, dict[str, Any]] = {}
        self.best: _Candidate | None = None

    def best_rmse(self) -> float:
        return self.done[self.best]["heldout_rmse"] if self.best is not None else float("inf")

    def final_cost(self, cand: _Candidate, restarts: int | None = None) -> float:
        """Estimated seconds of the final fit of ``cand`` on all the data.

        ``restarts`` starts (default: the fewest the final fit makes, ``final_restarts``).
        """
        p = cand.model(self.space, 1).n_params
        ratio = self.space.final_max_iter / max(self.space.max_iter, 1)
        starts = self.space.final_restarts if restarts is None else restarts
        return self.clock.cost(p, self.n_all) * ratio * starts / max(self.space.restarts, 1)

    def run(self, stage: str, cands: list[_Candidate]) -> _Candidate | None:
        """The stage's pick among ``cands`` scored in time; None when none was."""
        rows = []
        order = sorted(dict.fromkeys(cands), key=lambda c: c.model(self.space, 1).n_params)
        expect(self.say, sum(c not in self.done for c in order), f"nnoe {stage}")
        for cand in order:
            if cand not in self.done and not self._try(stage, cand):
                continue
            rows.append(self.done[cand])
        if not rows:
            return None
        chosen = _pick(rows, self.space.tolerance)
        pick = _Candidate(chosen["na"], tuple(chosen["nb"]), tuple(chosen["nk"]),
                          chosen["hidden"], chosen["decay"], chosen["seed"])
        self.best = pick
        return pick

    def _try(self, stage: str, cand: _Candidate) -> bool:
        """Score ``cand`` if the budget leaves room for it and a final fit; else note it."""
        p = cand.model(self.space, 1).n_params
        if self.table:  # the first candidate always runs: without it there is no model
            need = self.clock.cost(p, self.n_train) + max(
                self.final_cost(cand), self.final_cost(self.best) if self.best else 0.0)
            if not self.clock.allows(need):
                self.skipped.append({"stage": stage, **asdict(cand), "n_params": p,
                                     "reason": f"budget: needs about {need:.1f} s with its final "
                                               f"fit, {self._left():.1f} s left"})
                return False
        row = {"stage": stage, **_score(cand, self.folds, self.space, self.skip,
                                        self.best_rmse())}
        self.clock.learn(row["seconds"], p, self.n_train)
        self.done[cand] = row
        self.table.append(row)
        if self.best is None or (not row["abandoned"]
                                 and row["heldout_rmse"] < self.best_rmse()):
            self.best = cand
        gone = " (abandoned: clearly worse)" if row["abandoned"] else ""
        self.say(f"nnoe {stage}: {cand.label()}: held-out RMSE {row['heldout_rmse']:.4g}"
                 f"{gone} (FPE {row['fpe']:.4g}, {row['seconds']:.1f} s); best so far "
                 f"{self.best_rmse():.4g}; {self.clock.elapsed():.0f} s{self._of()}")
        return True

    def _left(self) -> float:
        budget = self.clock.budget
        return float("inf") if budget is None else budget - self.clock.elapsed()

    def _of(self) -> str:
        return "" if self.clock.budget is None else f" of {self.clock.budget:g} s"


@on_one_blas_thread
def select_nnoe(
    segments: Sequence[Segment], space: SearchSpace | None = None, progress: Report | None = None
) -> Selection:
    """Choose and train an NNOE for ``segments`` by held-out free-run error (module doc).

    Args:
        segments: the records ``(u (N x n_u), y (N,))``; several are separate experiments.
        space: candidates, settings and budget (default :class:`SearchSpace`).
        progress: called with one line per candidate trained, with the best so far.

    Raises:
        IdentificationError: records too short for the candidates, or bad data.
    """
    space = space or SearchSpace()
    space.check()
    return _select(segments, space, progress or (lambda _msg: None))


def _select(segments: Sequence[Segment], space: SearchSpace, say: Report) -> Selection:
    """:func:`select_nnoe` with its defaults resolved."""
    started = time.perf_counter()
    clock = _Clock(space.budget, started)
    n_u = segments[0][0].shape[1]
    _warm_up(n_u)
    folds = search_folds(segments, space)
    skip = max_candidate_lag(space, n_u)
    delays, delay_rows = _delays(folds, space, n_u, skip)
    say(f"nnoe delays (linear ARX, held-out): nk={list(delays)}; {clock.elapsed():.0f} s")
    n_all = sum(len(y) for _, y in segments)
    stages = _Stages(folds, space, skip, say, clock, n_all)
    best = _structure(stages, space, delays, n_all)
    assert best is not None  # the first candidate always runs
    best = _extend(stages, space, best)
    mse_n = stages.done[best]["train_mse_normalised"]
    best = stages.run("decay", [replace(best, decay=c * mse_n) for c in space.decays]) or best
    seeds = [replace(best, seed=space.seed + r) for r in range(space.seed_restarts)]
    best = stages.run("restart", [best, *seeds]) or best
    chosen = stages.done[best]
    say(f"nnoe: training {best.label()} on all the data (held-out RMSE "
        f"{chosen['heldout_rmse']:.4g}; {len(stages.table)} tried, {len(stages.skipped)} "
        f"skipped for the budget)")
    not_asked: dict[str, Any] = {"applied": False, "reason": "not asked"}
    pruning = _prune_plan(stages, space, best) if space.prune else not_asked
    probe = best.model(space, 1, final=True)
    final = best.model(space, _residual_count(segments, probe.max_lag), final=True)
    reserve = pruning.get("final_cost", 0.0) if pruning.get("remove") else 0.0
    final.set_params(restarts=_final_restarts(stages, space, best, reserve))
    say(f"nnoe: {final.restarts} start(s) of the final fit (the held-out seed first)")
    final.fit_segments(segments, space.final_max_iter)
    if space.final_ensemble > 0 and not pruning.get("remove"):
        final = merge_starts(final, segments, space.final_ensemble)
        say(f"nnoe: the final network is the mean of {final.merged_starts_} start(s) "
            f"(those within {space.final_ensemble:.0%} of the lowest training criterion)")
    if pruning.get("remove"):
        done = obs_prune(final, segments, steps=pruning["remove"],
                         retrain_iter=space.prune_retrain_iter)
        pruning.update(applied=True, removed=done.removed, weights=done.kept)
        say(f"nnoe: pruned {len(done.removed)} of {final.n_params} weights (OBS)")
    return Selection(final, chosen["heldout_rmse"], stages.table, delay_rows,
                     time.perf_counter() - started, stages.skipped, chosen["fold_rmse"],
                     space.budget, pruning)


def _prune_plan(stages: _Stages, space: SearchSpace, best: _Candidate) -> dict[str, Any]:
    """How many weights OBS should remove from the final network, by held-out error.

    The chosen candidate is fitted on each fold's training part and pruned there, each
    step scored by its free run on the fold's held-out part (:func:`.prune.pruning_count`);
    the final fit then loses that many weights. Skipped (and said why) when the budget
    cannot hold the fold prunes, the final fit and the final prune: a prune costs about
    ``p (retrain + 2) / (2 max_iter)`` fits of the network (p weights, one step each of
    a few criterion evaluations and Jacobians, against a fit's ``max_iter`` evaluations
    and about half as many Jacobians).
    """
    p = best.model(space, 1).n_params
    per_fit = stages.clock.cost(p, stages.n_train)
    steps_cost = p * (space.prune_retrain_iter + 2) / (2.0 * max(space.max_iter, 1))
    fold_cost = per_fit * (1.0 + steps_cost)
    final_cost = stages.final_cost(best) * steps_cost
    need = fold_cost + stages.final_cost(best) + final_cost
    if not stages.clock.allows(need):
        return {"applied": False, "reason": f"budget: needs about {need:.1f} s, "
                                            f"{stages._left():.1f} s left"}
    t0 = time.perf_counter()
    fits = []
    for fold in stages.folds:
        model = best.model(space, _residual_count(fold.train, best.model(space, 1).max_lag))
        model.fit_segments(fold.train, space.max_iter)
        fits.append((model, fold))
    remove, rmse = pruning_count(fits, stages.skip, space.prune_retrain_iter)
    stages.say(f"nnoe prune: held-out RMSE {rmse[0]:.4g} unpruned, {rmse[remove]:.4g} with "
               f"{remove} of {p} weights removed")
    return {"applied": False, "remove": remove, "heldout_rmse_by_count": rmse,
            "heldout_rmse": [rmse[0], rmse[remove]], "final_cost": final_cost,
            "estimated_s": round(fold_cost, 1), "seconds": round(time.perf_counter() - t0, 1),
            "reason": "" if remove else "no removal helped"}


def search_folds(segments: Sequence[Segment], space: SearchSpace) -> list[Fold]:
    """The held-out splits the search judges on.

    Several records: cross-validation over records. A single record of at least
    ``blocks * MIN_BLOCK`` samples whose tail would be shorter than ``LONG_TAIL`` is
    cut into ``blocks`` contiguous blocks, each a
    separate record (no regressor reaches across a cut), and each block is held out once:
    one tail of a single record is one draw of the excitation, and on the Duffing record
    of the benchmark the candidate that free-ran best on its last quarter (RMSE 0.013)
    free-ran at 0.064 on a fresh record, where one with twice its held-out error ranked
    4th reached 0.016. Otherwise the time-ordered tail (``tail``).
    """
    n = len(segments[0][1])
    if (len(segments) == 1 and space.blocks > 1 and n >= space.blocks * MIN_BLOCK
            and n * space.tail < LONG_TAIL):
        u, y = segments[0]
        edges = np.linspace(0, len(y), space.blocks + 1).round().astype(int)
        parts = [(u[a:b], y[a:b]) for a, b in itertools.pairwise(edges)]
        return make_folds(parts, space.tail, max_folds=space.blocks)
    return make_folds(segments, space.tail)


#: Fewest samples of a block when :func:`search_folds` cuts a single record.
MIN_BLOCK = 400
#: A tail of this many samples is kept as the one held-out part: it is a long draw of the
#: excitation, and blocks would triple every candidate's cost. On the shipped opacity
#: record (15 001 samples, 180 s budget, load 13) three blocks left time for 8 candidates
#: and a validation FIT of 85.7 %, where the tail's search reached 90.7 % (measured).
LONG_TAIL = 2000


def _final_restarts(stages: _Stages, space: SearchSpace, best: _Candidate,
                    reserve: float = 0.0) -> int:
    """Starts of the final fit: ``final_restarts``, more as the budget left allows.

    The final fit on all the data has no held-out data to judge its starts by, so it
    keeps the one of lowest training criterion (what ``NNOE.fit`` does); its first start
    is the seed the held-out data chose. On the Narendra system (1000 samples, the chosen
    na = nb = 2 and 10 units) the free-run test RMSE was 0.076 with one start, 0.066 with
    3 and 0.057 with 5 (measured), so the time left is spent there, up to
    ``final_restarts_max``.
    """
    low, high = space.final_restarts, max(space.final_restarts, space.final_restarts_max)
    if space.budget is None:
        return low
    left = space.budget - stages.clock.elapsed() - reserve  # reserve: the final prune
    per_start = stages.final_cost(best, 1)
    fits = int(left // per_start) if per_start > 0 else high
    return int(min(max(fits, low), high))


def _structure(stages: _Stages, space: SearchSpace, delays: tuple[int, ...],
               n: int) -> _Candidate | None:
    """Orders and hidden units: one joint grid on short records, else two stages."""
    n_u = len(delays)
    hidden = [space.hidden] if space.hidden is not None else list(space.hidden_candidates)
    orders = _orders(space)
    s = space.seed
    if n <= space.joint_below:
        return stages.run("structure", [_Candidate(na, (nb,) * n_u, delays, h, 0.0, s)
                                        for na, nb in orders for h in hidden])
    first = space.hidden if space.hidden is not None else space.hidden_for_order
    best = stages.run("order", [_Candidate(na, (nb,) * n_u, delays, first, 0.0, s)
                                for na, nb in orders])
    assert best is not None
    return stages.run("hidden", [replace(best, hidden=h) for h in hidden]) or best


def _extend(stages: _Stages, space: SearchSpace, best: _Candidate) -> _Candidate:
    """Beyond the grid's edge while the pick sits on it and the budget allows.

    A pick at the largest hidden-unit count or the largest orders says the grid stopped
    too early for this system: one step further (1.5 times the units; one more past
    output and input sample, or two input samples one delay earlier) is tried, up to
    ``EXTEND_STEPS`` times, and kept only on a
    held-out gain larger than the held-out estimate can resolve: beyond the grid the
    search is no longer comparing candidates a user offered, so it wants evidence. The
    relative standard error of an RMSE over n independent errors is about 1 / sqrt(2 n);
    free-run errors are correlated, so the gain must exceed 2 / sqrt(n) (and twice the
    tolerance), and on fewer than ``EXTEND_MIN_HELD`` held-out samples the grid is not
    left at all (on 300 noisy Narendra samples, 75 held out, one more order won the
    held-out tail by 24 % and simulated unstably on fresh data: measured).
    """
    n_u = len(best.nb)
    top = max(_orders(space), key=lambda o: (o[0] + o[1], o))
    n_held = stages.done[best]["n_held"]
    if n_held < EXTEND_MIN_HELD:
        return best
    margin = max(2.0 * space.tolerance, 2.0 / np.sqrt(n_held))
    for _ in range(EXTEND_STEPS):
        cands = []
        if space.hidden is None and best.hidden >= max(space.hidden_candidates):
            cands.append(replace(best, hidden=int(np.ceil(best.hidden * 1.5))))
        if (space.na is None and space.nb is None and best.na >= top[0]
                and best.nb[0] >= top[1]):
            cands.append(replace(best, na=best.na + 1, nb=(best.nb[0] + 1,) * n_u))
            if space.nk is None and min(best.nk) > 0:  # the delay may be past the first
                cands.append(replace(best, na=best.na + 1, nb=(best.nb[0] + 2,) * n_u,
                                     nk=tuple(k - 1 if k > 0 else k for k in best.nk)))
        if not cands:
            break
        new = stages.run("extend", [best, *cands])
        if new is None or new == best or not (
                stages.done[new]["heldout_rmse"]
                < (1.0 - margin) * stages.done[best]["heldout_rmse"]):
            stages.best = best
            break
        best = new
        top = (max(top[0], best.na), max(top[1], best.nb[0]))
    return best


#: How many times :func:`_extend` may step beyond the grid; the held-out errors of every
#: candidate are counted after the largest lag this allows, so all are judged alike.
EXTEND_STEPS = 3
#: Fewest held-out samples (after the lags) for :func:`_extend` to leave the grid.
EXTEND_MIN_HELD = 500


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
    grow = EXTEND_STEPS if space.na is None and space.nb is None else 0
    return max(max(na, nk + nb - 1) for na, nb in _orders(space)) + grow


# ----------------------------------------------------------------------- delays, linear
def _delays(
    folds: Sequence[Fold], space: SearchSpace, n_u: int, skip: int
) -> tuple[tuple[int, ...], list[dict[str, Any]]]:
    """Each input's delay: the one whose linear ARX(2, 2) model does best on held-out data.

    Best by one-step prediction error (``delay_criterion="prediction"``, the default), as
    the classical delay estimate compares ARX loss functions across delays: an input
    sample that does not act yet adds nothing to a one-step prediction, whatever the
    system's nonlinearity. A free run of a linear model of a nonlinear system
    (``"simulation"``) mixes the delay with how badly the linear model drifts: on the
    benchmark's Duffing oscillator (the output acts one sample after the input, the
    linear free runs at 0.75 of the output's standard deviation) delays 0, 1 and 2 came
    within 1.2 % of each other and 0 was taken, a network input that cannot act; the
    one-step errors were 0.104, 0.099, 0.107 and gave 1. On the other fit-search systems
    both criteria give the same delays (measured).
    """
    if space.nk is not None:
        return (int(space.nk),) * n_u, []
    nk = [1] * n_u
    rows = []
    # With several inputs, a second sweep revisits each delay with the others' choices:
    # the first sweep judged input 1 with the other inputs still at delay 1.
    for sweep in range(2 if n_u > 1 else 1):
        before = list(nk)
        for i in range(n_u):
            scores = {}
            for d in range(space.max_delay + 1):
                trial = [*nk[:i], d, *nk[i + 1 :]]
                scores[d] = _linear_heldout(folds, trial, skip,
                                            one_step=space.delay_criterion == "prediction")
                rows.append({"sweep": sweep, "input": i, "nk": d, "heldout_rmse": scores[d]})
            best = min(scores.values())
            nk[i] = min(d for d, v in scores.items() if v <= best * (1.0 + DELAY_TOLERANCE))
        if nk == before:
            break
    return tuple(nk), rows


#: The criteria :func:`_delays` can rank input delays by.
DELAY_CRITERIA = ("prediction", "simulation")
#: A delay within this fraction of the best linear held-out RMSE is preferred when smaller:
#: a delay too small costs the network one useless input sample, one too large loses the
#: input's first effect, and a linear model of a nonlinear system ranks them only roughly
#: (on the benchmark's Duffing oscillator, which acts after one sample, the linear fits'
#: best delay was 2, and the NNOE at delay 2 free-ran at 5 times the error of delay 1).
DELAY_TOLERANCE = 0.01


def _linear_heldout(folds: Sequence[Fold], nk: Sequence[int], skip: int, na: int = 2,
                    one_step: bool = False) -> float:
    """Held-out RMSE (normalised) of an ARX(na, 2) least-squares fit: free run, or ``one_step``."""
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
            if one_step:
                e = yn[start:] - (output_lags(yn, start, na) @ coef[:na] + c)
                sse, n = sse + float(e @ e), n + e.size
                continue
            den = np.concatenate([[1.0], -coef[:na]])
            from scipy.signal import lfilter, lfiltic  # here: seconds of import for a node

            zi = lfiltic([1.0], den, yn[start - 1 :: -1][:na])
            sim = lfilter([1.0], den, c, zi=zi)[0]
            e = yn[start:] - sim
            sse, n = sse + float(e @ e), n + e.size
    rmse = float(np.sqrt(sse / n)) if n else float("inf")
    return rmse if np.isfinite(rmse) else float("inf")
