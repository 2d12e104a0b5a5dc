"""``diesel-ros compare``: trade-off fronts of NN_U, the tuned baseline and the NMPC.

Each controller over a grid of its knob (eta_Op, lambda_min, opacity weight) and
several seeds, on evaluation profiles the neural controller never trained on; writes
DIR/compare.json, DIR/fronts_<plant>.png and prints the fronts as a table. The work is in
:mod:`diesel_ros.system.compare`.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Any

from diesel_ros.cli._run import (
    CommandError,
    SafeInterrupt,
    add_force,
    add_nn_u_options,
    check_number,
    check_scheduler,
    guarded,
    nn_u_params,
    recording_directory,
)


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``compare`` sub-command to the ``diesel-ros`` parser."""
    p = sub.add_parser("compare", help="fronts of the neural, baseline and NMPC controllers",
                       description=__doc__)
    p.add_argument("--model", required=True, type=Path, help="identified model directory")
    p.add_argument("--out", required=True, type=Path, help="output directory")
    p.add_argument("--plants", nargs="+", default=["neural", "physics"],
                   choices=("neural", "physics"))
    p.add_argument("--seeds", type=int, default=None, help="seeds per setting (default 10)")
    p.add_argument("--quick", action="store_true",
                   help="two knob values each, one seed, fig11 only, one training pass (for tests)")
    p.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1),
                   help="worker processes (without --scheduler)")
    p.add_argument("--scheduler", default="",
                   help="tcp://HOST:PORT of a Dask scheduler; its workers must see --out")
    p.add_argument("--profile-dir", type=Path, default=None,
                   help="directory of the profile YAMLs (default: the package's "
                        "config/profiles: fig11, tip_in_out, ramps; training)")
    p.add_argument("--no-noise", action="store_true",
                   help="no measurement noise on the physics plant")
    p.add_argument("--route", default="core", choices=("core", "nodes"),
                   help="run the bulk through the ROS-free core (default) or the nodes")
    add_nn_u_options(p)
    p.add_argument("--pretrain", action="store_true",
                   help="NN_U pre-trained by DAgger on the NMPC (extended inputs, 20 hidden "
                        "units), then online; default: the paper's NN_U, eq. (23)'s five "
                        "inputs, learning online from its initial law")
    p.add_argument("--pretrain-cache", type=Path, default=None,
                   help="directory caching the DAgger data sets (default: "
                        "$XDG_CACHE_HOME/diesel_ros/pretraining, else ~/.cache/...)")
    p.add_argument("--frozen", action="store_true",
                   help="evaluate NN_U with the weights it trained, frozen; default: it "
                        "keeps learning online while evaluated (each profile from the "
                        "trained weights), as the controller node does")
    p.add_argument("--eta-op", type=float, nargs="+", default=None, metavar="ETA",
                   help="NN_U's eta_Op grid (default 0 0.2 0.5 1 3 10 30)")
    p.add_argument("--starts", type=int, default=None,
                   help="NN_U's training starts per job; the one that tracks speed best on "
                        "the validation profile is kept (default 5; 1: the seed alone)")
    p.add_argument("--no-cross-check", action="store_true",
                   help="skip re-running one job per plant and controller through the nodes")
    add_force(p)
    p.set_defaults(func=guarded(run))


def _config_options(args: argparse.Namespace) -> dict[str, Any]:
    """The CompareConfig fields the options set, every option checked first."""
    check_number("--workers", args.workers, lo=1, hi=256)
    if args.seeds is not None:
        check_number("--seeds", args.seeds, lo=1, hi=1000)
    check_scheduler(args.scheduler)
    nn_u_params(args)  # --law, --opacity-smoothing, --recurrent-cap checked (CommandError)
    if not (args.model / "model.json").is_file():
        raise CommandError(f"--model {args.model} is not a model directory (no model.json)")
    kw: dict[str, Any] = {
        "plants": tuple(args.plants), "workers": args.workers, "scheduler": args.scheduler,
        "noise": not args.no_noise, "profile_dir": args.profile_dir,
        "route": args.route, "cross_check": not args.no_cross_check, "law": args.law,
        "opacity_smoothing": args.opacity_smoothing, "recurrent_cap": args.recurrent_cap,
        "pretrain": args.pretrain, "adapt": not args.frozen,
        "pretrain_cache": None if args.pretrain_cache is None else args.pretrain_cache.absolute()}
    if args.seeds is not None:
        kw["seeds"] = args.seeds
    if args.starts is not None:
        check_number("--starts", args.starts, lo=1, hi=100)
        kw["starts"] = args.starts
    if args.eta_op is not None:
        for eta in args.eta_op:
            check_number("--eta-op", eta, lo=0.0, hi=1e6)
        kw["eta_op"] = tuple(sorted(set(args.eta_op)))
    if args.profile_dir is not None:
        if not args.profile_dir.is_dir():
            raise CommandError(f"--profile-dir {args.profile_dir} is not a directory")
        kw["profile_dir"] = args.profile_dir.absolute()
    return kw


def run(args: argparse.Namespace) -> int:
    """Check the options, run the comparison into --out atomically, print the table."""
    from diesel_ros.system.compare import CompareConfig, run_compare
    from diesel_ros.system.compare_report import format_table

    kw = _config_options(args)
    model = args.model.absolute()
    with SafeInterrupt(), recording_directory(args.out, args.force) as out:
        cfg = (CompareConfig.quick(model, out, **kw) if args.quick
               else CompareConfig(model=model, out=out, **kw))
        try:
            result = run_compare(cfg)
        except FileNotFoundError as exc:
            raise CommandError(str(exc)) from None
        except OSError as exc:  # a Dask scheduler that does not answer
            raise CommandError(f"cannot reach --scheduler {args.scheduler}: {exc}") from None
    for name in result["figures"]:
        print(f"figure: {args.out / name}", file=sys.stderr)
    print(format_table(result))
    return 0
