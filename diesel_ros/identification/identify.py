"""The identification pipeline of paper section 2, as the ``identify`` command runs it.

1. Structure selection (Figure 2) of each sub-model by FPE, every sub-model trained as an
   output-error model of its own output on *measured* inputs: speed from T; intake
   pressure from speed; airflow from speed and pressure (static, na = 0, or dynamic:
   FPE decides); opacity from T, speed and airflow delayed by d, with d a candidate of
   the same FPE comparison (eq. (4): the paper chooses the lag space by FPE, so the
   delay is chosen the same way; the cross-correlation of opacity and T increments is
   reported beside it as a check).
2. The selected sub-models are connected (eq. (6)) and the complete model is simulated
   from the pump position alone on identification and validation data; the FIT of
   that free run is what the report gives, as in the paper's Figures 3-8.
"""

from __future__ import annotations

import json
import platform
import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .. import __version__
from ..fileformat import json_safe
from ..nnsysid.errors import IdentificationError
from ..nnsysid.metrics import fit_percent
from ..nnsysid.nnoe import NNOE, clone
from ..nnsysid.parallel import FitJob, FitPool
from ..nnsysid.selection import FitSettings, SelectionProblem, StructureSelection, select_structures
from ..nnsysid.settings import TrainingSettings
from ..progress import Report
from .engine_model import N_CYL, PUMP, DieselEngineModel, SubModel, engine_default_u_f_max_mg
from .storage import save_model

StructureSpec = tuple[int, tuple[int, ...], tuple[int, ...]]

#: Inputs of each sub-model, eq. (5)-(6) plus the airflow estimate.
SUBMODEL_INPUTS: dict[str, tuple[str, ...]] = {
    "speed": (PUMP,),
    "intake_pressure": ("speed",),
    "airflow": ("speed", "intake_pressure"),
    "opacity": (PUMP, "speed", "airflow"),
}
#: The structures the paper reports, eq. (6) (airflow has no published structure).
PAPER_REGRESSORS: dict[str, list[str]] = {
    "speed": ["speed(k-1)", "speed(k-2)", "pump_position(k-1)"],
    "intake_pressure": ["intake_pressure(k-1)", "speed(k-1)"],
    "opacity": ["opacity(k-1)", "pump_position(k-4)", "speed(k-4)", "airflow(k-4)"],
}
REQUIRED = (PUMP, "speed", "intake_pressure", "airflow", "opacity")
FIT_SIGNALS = ("speed", "intake_pressure", "airflow", "opacity")


def _grid(
    nas: Sequence[int], nbs: Sequence[int], nk: int, n_inputs: int
) -> tuple[StructureSpec, ...]:
    return tuple((na, (nb,) * n_inputs, (nk,) * n_inputs) for na in nas for nb in nbs)


@dataclass(frozen=True)
class IdentificationOptions(TrainingSettings):
    """Search space and training settings of :func:`identify_engine`.

    The defaults were tuned on 25-minute APRBS records of the virtual engine (the demo's
    bags): 55 output-error fits, about 1 to 1.5 minutes on two shared cores (see the
    report's timings). Fewer iterations already give nearly the same FIT (30 iterations:
    about 7 s, opacity FIT 2-3 points lower); more make the FPE comparisons of close
    structures more reliable.
    """

    speed_candidates: tuple[StructureSpec, ...] = _grid((1, 2, 3), (1, 2), 1, 1)
    intake_pressure_candidates: tuple[StructureSpec, ...] = _grid((1, 2), (1, 2), 1, 1)
    airflow_candidates: tuple[StructureSpec, ...] = (
        (0, (1, 1), (0, 0)),  # static map of the current speed and pressure
        (1, (1, 1), (0, 0)),  # first-order dynamics, direct feedthrough
        (1, (1, 1), (1, 1)),  # first-order dynamics, one-sample delay
    )
    opacity_orders: tuple[int, ...] = (1, 2)
    opacity_delays: tuple[int, ...] = (1, 2, 3, 4, 5, 6, 7)
    hidden_for_order: int = 10
    hidden_candidates: tuple[int, ...] = (2, 4, 6, 8, 10)
    final_restarts: int = 3
    max_iter: int = 200  # the shared TrainingSettings field, a longer default here
    n_workers: int = 2
    u_f_max_mg: float | None = None
    figures: bool = True

    def __post_init__(self) -> None:
        self.check_training("options")
        positive = ("hidden_for_order", "final_restarts", "n_workers")
        for name in positive:
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise IdentificationError(f"options.{name} must be an integer >= 1, got {value!r}")
        if not self.opacity_orders or not self.opacity_delays or not self.hidden_candidates:
            raise IdentificationError(
                "options: opacity_orders, opacity_delays and hidden_candidates must not be empty"
            )
        if any(d < 1 for d in self.opacity_delays):
            raise IdentificationError(f"options.opacity_delays must be >= 1: {self.opacity_delays}")

    def candidates(self) -> dict[str, list[StructureSpec]]:
        """Structure candidates per sub-model (opacity: every order x delay)."""
        opacity: list[StructureSpec] = [
            (na, (1, 1, 1), (d, d, d)) for d in self.opacity_delays for na in self.opacity_orders
        ]
        return {
            "speed": list(self.speed_candidates),
            "intake_pressure": list(self.intake_pressure_candidates),
            "airflow": list(self.airflow_candidates),
            "opacity": opacity,
        }


def _check_record(record: Mapping[str, np.ndarray], what: str) -> dict[str, np.ndarray]:
    missing = [s for s in REQUIRED if s not in record]
    if missing:
        raise IdentificationError(f"{what} data lacks signals {missing} (needs {list(REQUIRED)})")
    out = {}
    n = None
    for name in REQUIRED + tuple(s for s in record if s not in REQUIRED):
        arr = np.asarray(record[name], dtype=float)
        if arr.ndim != 1:
            raise IdentificationError(f"{what} data: {name} must be 1-D, got shape {arr.shape}")
        if n is None:
            n = arr.size
        if arr.size != n:
            raise IdentificationError(
                f"{what} data: {name} has {arr.size} samples, {REQUIRED[0]} has {n}"
            )
        if not np.all(np.isfinite(arr)):
            raise IdentificationError(f"{what} data: {name} contains NaN or infinite values")
        out[name] = arr
    assert n is not None
    if n < 100:
        raise IdentificationError(f"{what} data has {n} samples; at least 100 are needed")
    return out


def opacity_delay_xcorr(record: Mapping[str, np.ndarray], max_lag: int = 15) -> dict[str, Any]:
    """Lag of the peak cross-correlation of opacity and pump-position increments.

    Increments remove the operating-point levels, so the peak marks when a pump move
    shows up at the opacimeter: the transport delay plus part of the gas-mixing lag.
    """
    dT = np.diff(record[PUMP])
    dOp = np.diff(record["opacity"])
    dT = dT - dT.mean()
    dOp = dOp - dOp.mean()
    scale = float(np.linalg.norm(dT) * np.linalg.norm(dOp)) or 1.0
    r = [float(dT[: dT.size - k] @ dOp[k:]) / scale for k in range(max_lag + 1)]
    return {"lags": list(range(max_lag + 1)), "correlation": r, "peak_lag": int(np.argmax(r))}


def _initial(model: DieselEngineModel, record: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    n0 = model.max_lag
    return {name: record[name][:n0] for name in model.submodels}


@dataclass
class _Fits:
    """How the identified model reproduces one record (step 2 of the module docstring)."""

    complete: dict[str, float]  #: FIT % of the interconnected free run, driven by T alone
    own: dict[str, float]  #: FIT % of each sub-model simulated on measured inputs
    simulated: dict[str, np.ndarray]  #: the interconnected free run
    clips: dict[str, int]  #: samples of that run clipped to the training range


def _fits(model: DieselEngineModel, record: Mapping[str, np.ndarray]) -> _Fits:
    """Free-run FITs of the complete model and of each sub-model on ``record``."""
    n0 = model.max_lag
    sim = model.simulate(record[PUMP], _initial(model, record))
    clips = dict(model.last_clips)
    complete = {s: fit_percent(record[s][n0:], sim[s][n0:]) for s in FIT_SIGNALS if s in sim}
    own = {}
    for name, sub in model.submodels.items():
        u = np.column_stack([record[s] for s in sub.inputs])
        ys = sub.net.simulate(u, record[name][: sub.net.max_lag])
        own[name] = fit_percent(record[name][n0:], ys[n0:])
    return _Fits(complete, own, sim, clips)


def _final_restarts(
    problems: Mapping[str, SelectionProblem],
    selections: dict[str, StructureSelection],
    settings: FitSettings,
    opts: IdentificationOptions,
    pool: FitPool,
    say: Report,
) -> dict[str, list[dict[str, Any]]]:
    """Refit each selected structure from more seeds; keep the lowest criterion.

    The selection compares structures from one start each (measured here: the spread
    across seeds at a given structure is about 10 % of the MSE, less than the gaps
    between structures, so one start ranks them). The final model gets the best of
    ``final_restarts`` starts, the selection's own fit counting as the first.
    """
    jobs = [
        FitJob(problems[name].u, problems[name].y,
               clone(sel.model).set_params(seed=settings.seed + r, restarts=1),
               settings.max_iter, tag=(name, settings.seed + r))
        for name, sel in selections.items()
        for r in range(1, opts.final_restarts)
    ]
    if jobs:
        say(f"final restarts: {len(jobs)} fits at the selected structures")
    outcomes = pool.map(jobs)
    table: dict[str, list[dict[str, Any]]] = {}
    for name, sel in selections.items():
        tried = [(settings.seed, sel.model)]
        tried += [(o.tag[1], o.model) for o in outcomes if o.tag[0] == name and o.model is not None]
        table[name] = [
            {"seed": seed, "mse": m.mse_, "fpe": m.fpe_, "chosen": False} for seed, m in tried
        ]
        best = min(range(len(tried)), key=lambda i: tried[i][1].criterion_)
        table[name][best]["chosen"] = True
        sel.model = tried[best][1]
    return table


def _structure_report(sel: StructureSelection, sub: SubModel) -> dict[str, Any]:
    return {
        "inputs": list(sub.inputs),
        "regressors": sub.regressor_names(),
        "na": sel.na,
        "nb": sel.nb,
        "nk": sel.nk,
        "hidden": sel.hidden,
        "n_params": sub.net.n_params,
        "fpe": sub.net.fpe_,
        # FPE still falling at the largest count tried: more units might fit better still.
        "hidden_at_search_limit": sel.hidden == max(r["hidden"] for r in sel.hidden_table),
    }


def _paper_comparison(
    name: str, paper: list[str], sel: StructureSelection, chosen: dict[str, Any]
) -> dict[str, Any]:
    """The paper's regressors against the selected ones.

    Both FPEs are given when the paper's structure was among the candidates (stage 1,
    same hidden count).
    """
    inputs = SUBMODEL_INPUTS[name]
    out: dict[str, Any] = {
        "paper": paper,
        "selected": chosen["regressors"],
        "match": paper == chosen["regressors"],
    }
    best = min(r["fpe"] for r in sel.order_table if r.get("fpe") is not None)
    for row in sel.order_table:
        names = NNOE(row["na"], row["nb"], row["nk"], 1).regressor_names(name, inputs)
        if names == paper and row.get("fpe") is not None:
            out["paper_structure_fpe"] = row["fpe"]
            out["selected_structure_fpe"] = best
            out["fpe_ratio"] = row["fpe"] / best
    return out


def _versions() -> dict[str, str]:
    import scipy

    return {
        "diesel_ros": __version__,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
    }


def estimate_u_f_max(record: Mapping[str, np.ndarray]) -> float | None:
    """Full-travel fuel of the pump map (mg/cycle/cylinder) from a record's fuel flow.

    Eq. (3) with our pump map, ``mdot_f(k) = 1e-6 u_f_max T(k-1) w(k) n_cyl / (4 pi)``
    (the fuel of sample k was injected under the pump position held before it), solved
    for u_f_max sample by sample; the median ignores the samples where a governor
    (idle or maximum speed) overrides the map. None without a fuel_flow signal.
    """
    if "fuel_flow" not in record:
        return None
    T = np.asarray(record[PUMP], dtype=float)[:-1]
    w = np.asarray(record["speed"], dtype=float)[1:] * np.pi / 30.0
    mf = np.asarray(record["fuel_flow"], dtype=float)[1:]
    ok = (T > 0.05) & (w > 0)
    if np.count_nonzero(ok) < 10:
        return None
    ratio = mf[ok] * 4.0 * np.pi / (1e-6 * T[ok] * w[ok] * N_CYL)
    value = float(np.median(ratio))
    return value if np.isfinite(value) and value > 0 else None


def _pump_map_constant(
    opts: IdentificationOptions, train: Mapping[str, np.ndarray]
) -> tuple[float, str]:
    """u_f_max for fuel_flow and its source: given > estimated from the record > engine's."""
    if opts.u_f_max_mg is not None:
        return opts.u_f_max_mg, "options.u_f_max_mg"
    estimated = estimate_u_f_max(train)
    if estimated is not None:
        return estimated, "estimated from fuel_flow (eq. (3))"
    return engine_default_u_f_max_mg(), "EngineConfig default (assumed)"


def _selection_problems(
    train: Mapping[str, np.ndarray], opts: IdentificationOptions
) -> dict[str, SelectionProblem]:
    """Each sub-model's data (its output on *measured* inputs) and search space."""
    candidates = opts.candidates()
    return {
        name: SelectionProblem(
            np.column_stack([train[s] for s in SUBMODEL_INPUTS[name]]),
            train[name],
            candidates[name],
            opts.hidden_for_order,
            list(opts.hidden_candidates),
        )
        for name in SUBMODEL_INPUTS
    }


def _fit_settings(opts: IdentificationOptions) -> FitSettings:
    return opts.shared(FitSettings)


def _select(
    problems: Mapping[str, SelectionProblem],
    opts: IdentificationOptions,
    say: Report,
    timings: dict[str, float],
) -> tuple[dict[str, StructureSelection], dict[str, list[dict[str, Any]]]]:
    """Step 1 of the module docstring: select every sub-model, then refit from more seeds."""
    settings = _fit_settings(opts)
    n_fits = sum(len(p.candidates) for p in problems.values())
    n_fits += len(problems) * len(opts.hidden_candidates)
    say(f"structure selection: up to {n_fits} output-error fits on {opts.n_workers} worker(s)")
    t0 = time.perf_counter()
    with FitPool(opts.n_workers) as pool:
        selections = select_structures(problems, settings, pool, say)
        timings["selection_s"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        restarts_table = _final_restarts(problems, selections, settings, opts, pool, say)
        timings["final_restarts_s"] = time.perf_counter() - t0
    return selections, restarts_table


def _assemble(
    selections: Mapping[str, StructureSelection],
    train: Mapping[str, np.ndarray],
    sample_time: float,
    opts: IdentificationOptions,
) -> tuple[DieselEngineModel, str]:
    """Step 2: the selected sub-models connected as eq. (6); also the u_f_max source."""
    subs = [
        SubModel(name, SUBMODEL_INPUTS[name], selections[name].model) for name in SUBMODEL_INPUTS
    ]
    u_f_max, u_f_source = _pump_map_constant(opts, train)
    ranges = {s: [float(np.min(train[s])), float(np.max(train[s]))] for s in train}
    model = DieselEngineModel(
        subs,
        sample_time,
        u_f_max_mg=u_f_max,
        signal_ranges=ranges,
        info={"options": json_safe(asdict(opts)), "train_samples": int(train[PUMP].size)},
    )
    return model, u_f_source


def _report(
    model: DieselEngineModel,
    selections: Mapping[str, StructureSelection],
    restarts_table: dict[str, list[dict[str, Any]]],
    fits: Mapping[str, _Fits],
    records: Mapping[str, Mapping[str, np.ndarray]],
    u_f_source: str,
    opts: IdentificationOptions,
) -> dict[str, Any]:
    """report.json without figures and timings (see :func:`identify_engine`)."""
    structure = {
        name: _structure_report(selections[name], model.submodels[name]) for name in selections
    }
    paper = {
        name: _paper_comparison(name, regs, selections[name], structure[name])
        for name, regs in PAPER_REGRESSORS.items()
    }
    train, validation = records["train"], records["validation"]
    return {
        "structure": structure,
        "fpe": {name: sel.to_dict() for name, sel in selections.items()},
        "final_restarts": restarts_table,
        "fit": {split: f.complete for split, f in fits.items()},
        "fit_submodels": {split: f.own for split, f in fits.items()},
        "clipped_samples": {split: f.clips for split, f in fits.items()},
        "delay": {
            "d": model.delay,
            "method": "FPE over the opacity candidates (order x delay)",
            "cross_correlation": opacity_delay_xcorr(train),
        },
        "paper_structure": paper,
        "u_f_max_mg": {"value": model.u_f_max_mg, "source": u_f_source},
        "data": {
            "sample_time": model.sample_time,
            "train_samples": int(train[PUMP].size),
            "validation_samples": int(validation[PUMP].size),
        },
        "options": json_safe(asdict(opts)),
        "versions": _versions(),
    }


def _figures(
    out_dir: Path,
    sample_time: float,
    records: Mapping[str, Mapping[str, np.ndarray]],
    fits: Mapping[str, _Fits],
) -> list[str]:
    """Figures 3-8 (and airflow): measured against the free run, per data set."""
    from .figures import write_figures

    names = {"identification": "train", "validation": "validation"}
    measured = {label: records[split] for label, split in names.items()}
    simulated = {label: fits[split].simulated for label, split in names.items()}
    fit_values = {label: fits[split].complete for label, split in names.items()}
    return write_figures(out_dir, sample_time, measured, simulated, fit_values)


def identify_engine(
    train: Mapping[str, np.ndarray],
    validation: Mapping[str, np.ndarray],
    sample_time: float,
    out_dir: Path,
    *,
    options: IdentificationOptions | None = None,
    progress: Report | None = None,
) -> dict[str, Any]:
    """Identify the interconnected engine model and write model, report and figures.

    Args:
        train: identification data, signal name -> (N,) array, sampled every
            ``sample_time``; needs pump_position, speed, intake_pressure, airflow, opacity.
        validation: a second record, used only to compute the validation FIT.
        sample_time: Ts in seconds, stored with the model.
        out_dir: where model.json, weights.safetensors, report.json and PNGs go.
        options: search space and settings (defaults: :class:`IdentificationOptions`).
        progress: called with one-line progress messages.

    Returns:
        The report (also written as ``report.json``).

    Raises:
        IdentificationError: bad records, sample time or options, or every candidate
            fit of a sub-model failed.
    """
    started = time.perf_counter()
    opts = options or IdentificationOptions()
    say = progress or (lambda _msg: None)
    if not sample_time > 0:
        raise IdentificationError(f"sample_time must be > 0, got {sample_time}")
    records = {
        "train": _check_record(train, "identification"),
        "validation": _check_record(validation, "validation"),
    }
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    timings: dict[str, float] = {}
    problems = _selection_problems(records["train"], opts)
    selections, restarts_table = _select(problems, opts, say, timings)
    model, u_f_source = _assemble(selections, records["train"], sample_time, opts)

    t0 = time.perf_counter()
    fits = {split: _fits(model, record) for split, record in records.items()}
    timings["simulation_s"] = time.perf_counter() - t0
    say(
        "FIT validation (free-run, complete model): "
        + ", ".join(f"{k} {v:.1f} %" for k, v in fits["validation"].complete.items())
    )
    save_model(model, out_dir)
    report = _report(model, selections, restarts_table, fits, records, u_f_source, opts)
    if opts.figures:
        t0 = time.perf_counter()
        report["figures"] = _figures(out_dir, sample_time, records, fits)
        timings["figures_s"] = time.perf_counter() - t0
    timings["total_s"] = time.perf_counter() - started
    report["timings"] = {k: round(v, 3) for k, v in timings.items()}
    (out_dir / "report.json").write_text(json.dumps(json_safe(report), indent=2) + "\n")
    say(f"identification done in {timings['total_s']:.1f} s -> {out_dir}")
    return report
