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

from diesel_ros.cli._run import CommandError, guarded
from diesel_ros.system.loop import LoopSpec, at_rest, load_profile, run_loop

if TYPE_CHECKING:
    from diesel_ros.identification import DieselEngineModel
    from diesel_ros.signals.reference import ReferenceProfile


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``sweep`` sub-command to the ``diesel-ros`` parser."""
    p = sub.add_parser("sweep", help="train and evaluate the neural controller per eta_Op",
                       description=__doc__)
    p.add_argument("--model", required=True, type=Path, help="identified model directory")
    p.add_argument("--eta-op", type=float, nargs="+", default=[0.0, 0.2, 0.8])
    p.add_argument("--out", required=True, type=Path, help="output directory")
    p.add_argument("--plants", nargs="+", default=["neural", "physics"],
                   choices=("neural", "physics"))
    p.add_argument("--profile", default="", help="reference profile YAML (default: Fig. 11)")
    p.add_argument("--max-passes", type=int, default=15, help="training passes at most")
    p.add_argument("--min-passes", type=int, default=3, help="training passes at least")
    p.add_argument("--tol", type=float, default=0.02,
                   help="stop training when the pass criterion changes by less than this")
    p.add_argument("--executor", default="single", choices=("single", "events"))
    p.set_defaults(func=guarded(run))


def run(args: argparse.Namespace) -> int:
    """Run every plant x eta_Op pair plus the baseline, write metrics.json and figures.

    The eta_Op values are checked before any run starts, so a typo does not surface
    only after the first plant has been trained.
    """
    from diesel_ros.identification import load_model
    model = load_model(args.model)
    if any(not np.isfinite(e) or e < 0 for e in args.eta_op):
        raise CommandError("--eta-op values must be finite and >= 0")
    profile = load_profile(args.profile)
    args.out.mkdir(parents=True, exist_ok=True)
    runs = []
    for plant in args.plants:
        for eta in args.eta_op:
            runs.append(neural_run(args, model, profile, plant, eta))
        runs.append(evaluate(args, model, profile, plant, "baseline", None, None))
    (args.out / "metrics.json").write_text(json.dumps({"runs": runs}, indent=2))
    from diesel_ros.control.figures import sweep_figures

    for path in sweep_figures(args.out, runs, profile):
        print(f"figure: {path}", file=sys.stderr)
    print(format_table(runs))
    return 0


def _spec(args: argparse.Namespace, model: DieselEngineModel, profile: ReferenceProfile,
          plant: str, **kw: Any) -> LoopSpec:
    return LoopSpec(n_samples=profile.n_samples, plant=plant, model=args.model,
                    profile_file=args.profile, sample_time=profile.sample_time,
                    delay=int(model.delay), executor=args.executor,
                    **at_rest(profile, str(kw["controller"])), **kw)


def neural_run(args: argparse.Namespace, model: DieselEngineModel, profile: ReferenceProfile,
               plant: str, eta: float) -> dict[str, Any]:
    """Train pass after pass until the pass criterion settles, then evaluate frozen."""
    run_dir = args.out / plant / f"neural_eta{eta:g}"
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
    bag = args.out / plant / label / "bag"
    if bag.exists():
        raise CommandError(f"{bag} exists: sweep into a new --out directory")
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
    lines = [head]
    for r in runs:
        eta = "-" if r["eta_op"] is None else f"{r['eta_op']:g}"
        lines.append(f"{r['plant']:8} {r['controller']:10} {eta:>6} {r['speed_rmse']:10.1f} "
                     f"{r['speed_rmse_transient']:10.1f} {r['opacity_peak']:8.2f} "
                     f"{r['opacity_excess']:9.3f}")
    return "\n".join(lines)
