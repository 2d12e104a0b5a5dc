"""``diesel-ros sweep``: paper section 3.2, the eta_Op sweep against the classical baseline.

For each plant (the identified model, as in the paper, and the physics engine, the "real
engine" test the paper leaves for later) and each eta_Op: train the neural controller
online on the reference profile, pass after pass from rest, until the criterion settles;
then evaluate it with frozen weights while the recorder writes a bag; run the baseline on
the same profile. Metrics are computed from the recorded bags.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from diesel_ros.cli._run import (
    METRIC_UNITS,
    CommandError,
    SafeInterrupt,
    add_force,
    add_nn_u_options,
    check_number,
    check_output,
    guarded,
    nn_u_params,
    recording_directory,
)
from diesel_ros.outputs import write_atomic
from diesel_ros.system.loop import LoopSpec, at_rest, load_profile, run_loop

if TYPE_CHECKING:
    from diesel_ros.identification import DieselEngineModel
    from diesel_ros.signals.reference import ReferenceProfile


#: the sweep's eta_Op values: the paper's trend from 0 over 0.2 to 0.8, and 3, where NN_U
#: cuts the opacity on nearly every network seed (docs/COMPARE.md, "the sweep's grid")
ETA_OP = (0.0, 0.2, 0.8, 3.0)


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``sweep`` sub-command to the ``diesel-ros`` parser."""
    p = sub.add_parser("sweep", help="train and evaluate the neural controller per eta_Op",
                       description=__doc__)
    p.add_argument("--model", required=True, type=Path, help="identified model directory")
    p.add_argument("--eta-op", type=float, nargs="+", default=list(ETA_OP))
    p.add_argument("--out", required=True, type=Path, help="output directory")
    p.add_argument("--plants", nargs="+", default=["neural", "physics"],
                   choices=("neural", "physics"))
    p.add_argument("--profile", default="", help="reference profile YAML (default: Fig. 11)")
    p.add_argument("--max-passes", type=int, default=15, help="training passes at most")
    p.add_argument("--min-passes", type=int, default=3, help="training passes at least")
    p.add_argument("--tol", type=float, default=0.02,
                   help="stop training when the pass criterion changes by less than this")
    p.add_argument("--executor", default="single", choices=("single", "events"))
    add_nn_u_options(p)
    add_force(p)
    p.set_defaults(func=guarded(run))


def check_args(args: argparse.Namespace) -> None:
    """Every option checked before the model is loaded or a directory created."""
    for eta in args.eta_op:
        check_number("--eta-op", eta, lo=0.0)
    check_number("--max-passes", args.max_passes, lo=1, hi=10**4)
    check_number("--min-passes", args.min_passes, lo=1, hi=10**4)
    if args.min_passes > args.max_passes:
        raise CommandError(f"--min-passes ({args.min_passes}) must not exceed --max-passes "
                           f"({args.max_passes})")
    check_number("--tol", args.tol, lo=0.0)
    nn_u_params(args)
    check_output(args.out, args.force)


def run(args: argparse.Namespace) -> int:
    """Run every plant x eta_Op pair plus the baseline, write metrics.json and figures.

    The options are checked before any run starts, so a typo does not surface only
    after the first plant has been trained. The bags are written in ``args.out`` from
    the first message (a killed sweep leaves them there for ``diesel-ros bag recover``);
    metrics.json appears whole, and last.
    """
    from diesel_ros.identification import load_model

    check_args(args)
    model = load_model(args.model)
    profile = load_profile(args.profile)
    with SafeInterrupt(), recording_directory(args.out, args.force) as work:
        args.work = work
        runs = []
        for plant in args.plants:
            for eta in args.eta_op:
                runs.append(neural_run(args, model, profile, plant, eta))
            runs.append(evaluate(args, model, profile, plant, "baseline", None, None))
        from diesel_ros.control.figures import sweep_figures

        figures = [path.name for path in sweep_figures(work, runs, profile)]
        runs = [{**r, "bag": str(args.out / Path(r["bag"]).relative_to(work))} for r in runs]
        write_atomic(work / "metrics.json", json.dumps(
            {"runs": runs, "units": _units(runs)}, indent=2))
    for name in figures:
        print(f"figure: {args.out / name}", file=sys.stderr)
    print(format_table(runs))
    return 0


def _units(runs: list[dict[str, Any]]) -> dict[str, str]:
    keys = {k for r in runs for k in r}
    return {k: v for k, v in METRIC_UNITS.items() if k in keys}


def _spec(args: argparse.Namespace, model: DieselEngineModel, profile: ReferenceProfile,
          plant: str, **kw: Any) -> LoopSpec:
    rest = at_rest(profile, str(kw["controller"]))
    if kw["controller"] == "neural":
        rest["controller_params"] = {**rest["controller_params"], **nn_u_params(args)}
    return LoopSpec(n_samples=profile.n_samples, plant=plant, model=args.model,
                    profile_file=args.profile, sample_time=profile.sample_time,
                    delay=int(model.delay), executor=args.executor, **rest, **kw)


def neural_run(args: argparse.Namespace, model: DieselEngineModel, profile: ReferenceProfile,
               plant: str, eta: float) -> dict[str, Any]:
    """Train pass after pass until the pass criterion settles, then evaluate frozen."""
    run_dir = args.work / plant / f"neural_eta{eta:g}"
    weights: Path | None = None
    history: list[float] = []
    for i in range(args.max_passes):
        save = run_dir / f"controller_pass{i}"
        result = run_loop(_spec(args, model, profile, plant, controller="neural", eta_op=eta,
                                learning=True, weights=weights, save_weights=save,
                                label=f"{plant} eta_Op={eta:g} training pass {i + 1}"))
        history.append(0.5 * float(np.sum(result.criterion)))
        weights = save
        if i + 1 >= args.min_passes and len(history) > 1:
            change = abs(history[-1] - history[-2]) / max(abs(history[-2]), 1e-12)
            if change < args.tol:
                break
    metrics = evaluate(args, model, profile, plant, "neural", eta, weights)
    metrics["training_passes"] = len(history)
    metrics["training_criterion"] = history
    return metrics


def evaluate(args: argparse.Namespace, model: DieselEngineModel, profile: ReferenceProfile,
             plant: str, controller: str, eta: float | None,
             weights: Path | None) -> dict[str, Any]:
    """One frozen-weights run recorded to a bag; metrics from that bag."""
    from diesel_ros.bag import read_signals
    from diesel_ros.control import closed_loop_metrics

    label = "baseline" if controller == "baseline" else f"neural_eta{eta:g}"
    bag = args.work / plant / label / "bag"
    if bag.exists():
        raise CommandError(f"--eta-op {eta:g} is given twice")
    run_loop(_spec(args, model, profile, plant, controller=controller, eta_op=eta or 0.0,
                   learning=False, weights=weights, bag=bag,
                   label=f"{plant} {label} evaluation"))
    sig = read_signals(bag).signals
    n = len(sig["speed"])
    record = {"speed": sig["speed"], "opacity": sig["opacity"],
              "speed_ref": profile.speed_array(n), "opacity_ref": profile.opacity_array(n)}
    metrics = closed_loop_metrics(record, profile.sample_time)
    return {"controller": controller, "eta_op": eta, "plant": plant, "bag": str(bag),
            **{k: float(v) for k, v in metrics.items()}}


def format_table(runs: list[dict[str, Any]]) -> str:
    """The sweep metrics as a fixed-width text table, one row per run, for the terminal."""
    head = (f"{'plant':8} {'controller':10} {'eta_op':>6} {'speed_rmse':>10} "
            f"{'transient':>10} {'op_peak':>8} {'op_excess':>9}")
    units = f"{'':8} {'':10} {'':>6} {'rpm':>10} {'rpm':>10} {'%':>8} {'% s':>9}"
    lines = [head, units]
    for r in runs:
        eta = "-" if r["eta_op"] is None else f"{r['eta_op']:g}"
        lines.append(f"{r['plant']:8} {r['controller']:10} {eta:>6} {r['speed_rmse']:10.1f} "
                     f"{r['speed_rmse_transient']:10.1f} {r['opacity_peak']:8.2f} "
                     f"{r['opacity_excess']:9.3f}")
    return "\n".join(lines)
