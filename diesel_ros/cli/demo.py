"""``diesel-ros demo``: the whole pipeline, record -> identify -> sweep, into one folder."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from diesel_ros.cli import sweep
from diesel_ros.cli._run import (
    SafeInterrupt,
    add_force,
    check_number,
    check_output,
    guarded,
    recording_directory,
)


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``demo`` sub-command to the ``diesel-ros`` parser."""
    p = sub.add_parser("demo", help="record, identify and sweep, end to end")
    p.add_argument("--out", required=True, type=Path, help="output directory to create")
    p.add_argument("--duration", type=float, default=1500.0,
                   help="engine seconds of each identification/validation recording")
    p.add_argument("--eta-op", type=float, nargs="+", default=list(sweep.ETA_OP))
    p.add_argument("--quick", action="store_true", help="smaller identification search")
    add_force(p)
    p.set_defaults(func=guarded(run))


def run(args: argparse.Namespace) -> int:
    """Run record, bag info, record, identify and sweep into ``args.out``, in that order.

    Each step goes through :func:`diesel_ros.cli.main`, exactly as typed on the command
    line, so the demo exercises the commands users run. Like every command it refuses
    an existing ``args.out`` unless ``--force``. Its recordings are written in
    ``args.out`` from the first message (a killed demo leaves them there for ``diesel-ros
    bag recover``); the model appears whole or not at all.

    Returns:
        0, or the exit code of the first step that failed.
    """
    # identify needs 1000 samples of each record (cli/identify.py MIN_SAMPLES)
    check_number("--duration", args.duration, lo=100.0)
    for eta in args.eta_op:
        check_number("--eta-op", eta, lo=0.0)
    check_output(args.out, args.force)
    try:
        with SafeInterrupt(), recording_directory(args.out, args.force) as out:
            code = _steps(out, args)
            if code:
                raise _StepFailedError(code)  # what was recorded stays in args.out
    except _StepFailedError as failed:
        return failed.code
    print(f"\ndemo done: {args.out}/model/report.json, {args.out}/sweep/metrics.json and "
          "figures")
    return 0


class _StepFailedError(Exception):
    def __init__(self, code: int) -> None:
        super().__init__(code)
        self.code = code


def _steps(out: Path, args: argparse.Namespace) -> int:
    """Run the demo's commands into ``out``; the exit code of the first that failed."""
    from diesel_ros.cli import main

    steps = [
        ["record", "--out", str(out / "identification"), "--duration", str(args.duration),
         "--seed", "1", "--signal", "aprbs", "--noise", "--low", "0.1", "--high", "0.9"],
        ["bag", "info", str(out / "identification")],
        ["record", "--out", str(out / "validation"), "--duration", str(args.duration),
         "--seed", "2", "--signal", "aprbs", "--noise", "--low", "0.1", "--high", "0.9"],
        ["identify", str(out / "identification"), "--validation", str(out / "validation"),
         "--out", str(out / "model"), *(["--quick"] if args.quick else [])],
        ["sweep", "--model", str(out / "model"), "--out", str(out / "sweep"),
         "--eta-op", *[f"{e:g}" for e in args.eta_op]],
    ]
    for argv in steps:
        print(f"\n== diesel-ros {' '.join(argv)}", file=sys.stderr, flush=True)
        code = main(argv)
        if code:
            return code
    return 0
