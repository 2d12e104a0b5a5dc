"""``diesel-ros fit``: a MISO model of any system from CSV files or bags.

Each DATA is one experiment (a CSV file or a bag directory). The structure is chosen by
the free-run error on held-out data (cross-validation over experiments, or over blocks of
a single record, or its last quarter when it is short), within ``--budget`` seconds;
``--na/--nb/--nk/--hidden`` fix parts of it. The model directory is written complete or
not at all.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

from diesel_ros.cli._run import CommandError, guarded
from diesel_ros.progress import Progress, Report

#: Default ``--budget`` (s): the whole default search of a few inputs and some thousand
#: samples fits in it on 2 busy cores, with room for the restarts of the chosen structure.
DEFAULT_BUDGET = 180.0


def columns(text: str) -> list[str]:
    """``A,B`` as ``["A", "B"]`` (spaces around names dropped)."""
    names = [n.strip() for n in text.split(",")]
    if not all(names):
        raise argparse.ArgumentTypeError(f"empty column name in {text!r}")
    return names


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``fit`` sub-command to the ``diesel-ros`` parser."""
    p = sub.add_parser("fit", help="fit a model of one output from CSV files or bags",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("data", nargs="+", type=Path, help="CSV files or bag directories")
    p.add_argument("--inputs", required=True, type=columns, help="input columns or topics, A,B")
    p.add_argument("--output", required=True, help="output column or topic")
    p.add_argument("--out", required=True, type=Path, help="model directory to write")
    p.add_argument("--kind", choices=("auto", "nnoe", "deep"), default="nnoe",
                   help="nnoe (default), deep (torch), or auto: both, the better held-out wins")
    p.add_argument("--na", type=int, help="past outputs in the regressor (NNOE)")
    p.add_argument("--nb", type=int, help="past samples of each input (NNOE)")
    p.add_argument("--nk", type=int, help="delay of each input in samples (NNOE)")
    p.add_argument("--hidden", type=int, help="hidden units (NNOE)")
    p.add_argument("--holdout", type=float, default=0.25,
                   help="held-out fraction of a single record too short to cut into blocks "
                        "(default 0.25)")
    p.add_argument("--blocks", type=int, default=3,
                   help="a single record of at least 400 samples a block is cut into this many "
                        "blocks, each held out once (default 3; 1: the time-ordered tail)")
    p.add_argument("--max-iter", type=int, default=None, help="LM iterations per NNOE fit")
    p.add_argument("--deep-steps", type=int, default=None, help="Adam steps of the deep model")
    p.add_argument("--deep-seconds", type=float, default=None,
                   help="training time limit of the deep model")
    p.add_argument("--device", choices=("auto", "cpu", "cuda"), default="auto",
                   help="torch device of the deep model")
    p.add_argument("--budget", type=float, default=DEFAULT_BUDGET,
                   help="wall time in seconds the search may use, loading the data and the "
                        f"final fit included (default {DEFAULT_BUDGET:g}); what it had no time "
                        "for is listed in the report")
    p.add_argument("--prune", action=argparse.BooleanOptionalAction, default=None,
                   help="OBS-prune the chosen NNOE (weights chosen on held-out data) when the "
                        "budget allows; default: the library's (SearchSpace.prune)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.set_defaults(func=guarded(run))


def _check_args(args: argparse.Namespace) -> None:
    for name, low in (("na", 0), ("nb", 1), ("nk", 0), ("hidden", 1), ("max_iter", 1),
                      ("blocks", 1), ("deep_steps", 1)):
        value = getattr(args, name)
        if value is not None and value < low:
            raise CommandError(f"--{name.replace('_', '-')} must be >= {low}, got {value}")
    if not args.budget > 0 or args.budget == float("inf"):
        raise CommandError(f"--budget must be a positive number of seconds, got {args.budget}")
    if not 0 < args.holdout < 1:
        raise CommandError(f"--holdout must be between 0 and 1, got {args.holdout}")
    if args.output in args.inputs:
        raise CommandError(f"{args.output!r} is both an input and the output")
    if args.out.exists() and not args.out.is_dir():
        raise CommandError(f"--out {args.out} exists and is not a directory")
    if args.out.is_dir() and any(args.out.iterdir()) and not (args.out / "model.json").exists():
        raise CommandError(f"{args.out} exists and is not a model directory: not replaced")


def _space(args: argparse.Namespace, used: float) -> Any:
    """The search space of the arguments; ``used`` seconds of the budget are already spent."""
    from diesel_ros.nnsysid import SearchSpace

    space = replace(SearchSpace(), na=args.na, nb=args.nb, nk=args.nk, hidden=args.hidden,
                    tail=args.holdout, seed=args.seed, blocks=args.blocks,
                    budget=max(args.budget - used, 1e-3))
    if args.prune is not None:
        space = replace(space, prune=args.prune)
    if args.max_iter is not None:
        space = replace(space, max_iter=args.max_iter, final_max_iter=args.max_iter)
    return space


def _deep(args: argparse.Namespace) -> Any:
    if args.kind == "nnoe":
        return None
    from diesel_ros.fitting.deep import DeepSettings

    settings = replace(DeepSettings(), seed=args.seed, device=args.device)
    if args.deep_steps is not None:
        settings = replace(settings, max_steps=args.deep_steps)
    if args.deep_seconds is not None:
        settings = replace(settings, max_seconds=args.deep_seconds)
    return settings


def run(args: argparse.Namespace) -> int:
    """Load the experiments, fit, write the model; a JSON summary goes to stdout."""
    from diesel_ros.fitting.dataset import load_experiments
    from diesel_ros.fitting.generic import fit_model, save_model_dir

    _check_args(args)
    started = time.monotonic()
    experiments = load_experiments(args.data, args.inputs, args.output)

    # The Progress itself goes down to the selection, so that it can show a bar there.
    say: Report = (lambda _msg: None) if args.quiet else Progress()

    say(f"fit: {len(experiments)} experiment(s), "
        f"{sum(e.n_samples for e in experiments)} samples, kind {args.kind}")
    model = fit_model(experiments, args.inputs, args.output, args.kind,
                      _space(args, time.monotonic() - started), _deep(args), say)
    model.report["fit_seconds"] = round(time.monotonic() - started, 2)
    model.report["budget_seconds"] = args.budget
    save_model_dir(model, args.out)
    summary = _summary(model.report)
    for line in _summary_lines(summary):
        say(line)
    print(json.dumps({"kind": model.kind, "heldout_rmse": model.heldout_rmse,
                      "seconds": model.report["fit_seconds"], "budget": args.budget,
                      **summary, "out": str(args.out)}, indent=2))
    return 0


def _summary(report: dict[str, Any]) -> dict[str, Any]:
    """What the search tried and skipped, from the model's report (JSON-ready)."""
    out: dict[str, Any] = {}
    if "selected" in report:
        sel = report["selected"]
        out["structure"] = {k: sel[k] for k in ("na", "nb", "nk", "hidden", "weight_decay", "seed")}
        out["merged_starts"] = int(report.get("merged_starts", 1))
    if "candidates" in report:
        out["tried"] = report.get("tried", len(report["candidates"]))
        out["abandoned"] = report.get("abandoned", 0)
        out["skipped"] = [f"{s['stage']}: na={s['na']} nb={s['nb']} hidden={s['hidden']} "
                          f"decay={s['decay']:.3g} seed={s['seed']} ({s['reason']})"
                          for s in report.get("skipped", [])]
    out["skipped"] = out.get("skipped", []) + list(report.get("auto_skipped", []))
    if "auto" in report:
        out["auto"] = report["auto"]
    return out


def _summary_lines(summary: dict[str, Any]) -> list[str]:
    lines = []
    if "structure" in summary:
        starts = summary.get("merged_starts", 1)
        mean = f" (the mean of {starts} starts)" if starts > 1 else ""
        lines.append(f"fit: chose {summary['structure']}{mean}; {summary['tried']} candidate(s) "
                     f"tried ({summary['abandoned']} abandoned early), "
                     f"{len(summary['skipped'])} skipped")
    lines += [f"fit: skipped {s}" for s in summary["skipped"]]
    return lines
