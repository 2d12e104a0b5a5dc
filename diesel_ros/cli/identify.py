"""``diesel-ros identify``: paper section 2 from two bags (identification, validation)."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from diesel_ros.cli._run import (
    CommandError,
    add_force,
    check_number,
    check_output,
    guarded,
    output_directory,
)

if TYPE_CHECKING:
    import numpy as np

    from diesel_ros.identification import IdentificationOptions

#: Signals the Diesel model needs from each bag.
NEEDED = ("pump_position", "speed", "intake_pressure", "airflow", "opacity")

#: Fewest samples of a record: about ten per weight of the largest candidate network
#: (hidden 10 on up to 8 regressors) for identification; enough free-run for validation.
MIN_SAMPLES = {"identification": 1000, "validation": 300}
#: Fewest changes of the pump position level, and its least spread (std), for a record
#: to excite the dynamics the structures are chosen on.
MIN_LEVEL_CHANGES = 10
MIN_PUMP_STD = 0.02
#: A validation FIT below this (%) is reported as a warning on stderr.
POOR_FIT = 50.0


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
    add_force(p)
    p.set_defaults(func=guarded(run))


def check_args(args: argparse.Namespace) -> None:
    """The options checked before any bag is read or any directory created."""
    check_number("--seed", args.seed, lo=0, hi=2**31 - 1)
    check_number("--workers", args.workers, lo=1, hi=256)
    if args.max_iter is not None:
        check_number("--max-iter", args.max_iter, lo=1, hi=10**6)
    check_output(args.out, args.force)


def check_record(bag: Path, data: dict[str, np.ndarray], ts: float, role: str) -> None:
    """Refuse a record too short or too flat to identify (or validate) the structure on."""
    import numpy as np

    n, need = len(data["pump_position"]), MIN_SAMPLES[role]
    if n < need:
        raise CommandError(
            f"{role} record {bag} holds {n} samples ({(n - 1) * ts:.1f} s); {role} needs at "
            f"least {need} ({(need - 1) * ts:.0f} s at Ts = {ts:g} s): record longer")
    pump = np.asarray(data["pump_position"], dtype=float)
    changes = int(np.count_nonzero(np.abs(np.diff(pump)) > 1e-3))
    if changes < MIN_LEVEL_CHANGES or float(np.std(pump)) < MIN_PUMP_STD:
        raise CommandError(
            f"{role} record {bag} does not excite the engine: the pump position changes "
            f"{changes} times with std {float(np.std(pump)):.3f} (need >= "
            f"{MIN_LEVEL_CHANGES} changes and std >= {MIN_PUMP_STD}); record an aprbs")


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
    from diesel_ros.progress import Progress

    check_args(args)
    train, ts = load_record(args.bag)
    validation, ts_val = load_record(args.validation)
    if abs(ts - ts_val) > 1e-9:
        raise CommandError(f"sample times differ: {args.bag} {ts} s, {args.validation} {ts_val} s")
    check_record(args.bag, train, ts, "identification")
    check_record(args.validation, validation, ts_val, "validation")
    options = quick_options() if args.quick else IdentificationOptions()
    changes: dict[str, object] = {"n_workers": args.workers, "seed": args.seed,
                                  "figures": not args.no_figures}
    if args.max_iter is not None:
        changes["max_iter"] = args.max_iter
    options = _replace(options, **changes)
    started = time.monotonic()
    with output_directory(args.out, args.force) as out:
        report = identify_engine(train, validation, ts, out, options=options,
                                 progress=Progress())
    _warn_poor_fit(report.get("fit") or {})
    print(json.dumps({"fit": report.get("fit"), "fit_units": "% (100 (1 - ||y - y_sim|| / "
                      "||y - mean y||))", "seconds": round(time.monotonic() - started, 1),
                      "out": str(args.out)}, indent=2))
    return 0


def _warn_poor_fit(fit: dict[str, Any]) -> None:
    """Say so on stderr when the model validates poorly: it still was written."""
    for signal, value in (fit.get("validation") or {}).items():
        if isinstance(value, (int, float)) and value < POOR_FIT:
            print(f"warning: validation FIT of {signal} is {value:.1f} % (< {POOR_FIT:g} %): "
                  "the model predicts it poorly; record longer or more exciting data",
                  file=sys.stderr)


def quick_options() -> IdentificationOptions:
    """A small search for smoke tests and CI: same pipeline, fewer candidates."""
    from diesel_ros.identification import IdentificationOptions

    return _replace(IdentificationOptions(), hidden_candidates=(3, 6), hidden_for_order=6,
                    opacity_orders=(1,), opacity_delays=(3, 4, 5), max_iter=30, narx_iter=20)


def _replace(options: IdentificationOptions, **changes: Any) -> IdentificationOptions:
    from dataclasses import replace

    return replace(options, **changes)
