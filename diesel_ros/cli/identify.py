"""``diesel-ros identify``: paper section 2 from two bags (identification, validation)."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from diesel_ros.cli._run import CommandError, guarded

if TYPE_CHECKING:
    import numpy as np

    from diesel_ros.identification import IdentificationOptions

#: Signals the Diesel model needs from each bag.
NEEDED = ("pump_position", "speed", "intake_pressure", "airflow", "opacity")


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``identify`` sub-command to the ``diesel-ros`` parser."""
    p = sub.add_parser("identify", help="identify the neural engine model from bags",
                       description="Structure selection by FPE, Levenberg-Marquardt training "
                                   "of the three interconnected NNOE sub-models, validation.")
    p.add_argument("bag", type=Path, help="identification bag")
    p.add_argument("--validation", required=True, type=Path, help="validation bag")
    p.add_argument("--out", required=True, type=Path, help="model directory to write")
    p.add_argument("--workers", type=int, default=2, help="processes for the selection")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--max-iter", type=int, default=None, help="LM iterations per fit")
    p.add_argument("--quick", action="store_true",
                   help="small candidate sets and few iterations (smoke tests)")
    p.add_argument("--no-figures", action="store_true")
    p.set_defaults(func=guarded(run))


def load_record(bag: Path) -> tuple[dict[str, np.ndarray], float]:
    """The signals identification needs, on the sample grid, and the sample time."""
    from diesel_ros.bag import read_signals

    data = read_signals(bag)
    missing = [s for s in NEEDED if s not in data.signals]
    if missing:
        raise CommandError(f"bag {bag} lacks the signal(s) {', '.join(missing)} "
                           f"(topics /engine/{missing[0]} ...)")
    return {s: data.signals[s] for s in NEEDED}, data.sample_time


def run(args: argparse.Namespace) -> int:
    """Identify the Diesel model from the two bags and write it to ``args.out``.

    Both bags must share the sample time: the NNOE regressors count samples, so a model
    validated on another grid would be validated on other dynamics. Progress goes to
    stderr, the FIT summary to stdout as JSON.
    """
    from diesel_ros.identification import IdentificationOptions, identify_engine

    train, ts = load_record(args.bag)
    validation, ts_val = load_record(args.validation)
    if abs(ts - ts_val) > 1e-9:
        raise CommandError(f"sample times differ: {args.bag} {ts} s, {args.validation} {ts_val} s")
    options = quick_options() if args.quick else IdentificationOptions()
    changes: dict[str, object] = {"n_workers": args.workers, "seed": args.seed,
                                  "figures": not args.no_figures}
    if args.max_iter is not None:
        changes["max_iter"] = args.max_iter
    options = _replace(options, **changes)
    started = time.monotonic()
    report = identify_engine(train, validation, ts, args.out, options=options,
                             progress=lambda msg: print(msg, file=sys.stderr, flush=True))
    print(json.dumps({"fit": report.get("fit"), "seconds": round(time.monotonic() - started, 1),
                      "out": str(args.out)}, indent=2))
    return 0


def quick_options() -> IdentificationOptions:
    """A small search for smoke tests and CI: same pipeline, fewer candidates."""
    from diesel_ros.identification import IdentificationOptions

    return _replace(IdentificationOptions(), hidden_candidates=(3, 6), hidden_for_order=6,
                    opacity_orders=(1,), opacity_delays=(3, 4, 5), max_iter=30, narx_iter=20)


def _replace(options: IdentificationOptions, **changes: Any) -> IdentificationOptions:
    from dataclasses import replace

    return replace(options, **changes)
