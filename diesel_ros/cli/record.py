"""``diesel-ros record``: engine + excitation + recorder in one process, in lockstep."""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

from diesel_ros.cli._run import (
    CommandError,
    SafeInterrupt,
    add_force,
    check_number,
    guarded,
    recording_directory,
)


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``record`` sub-command to the ``diesel-ros`` parser."""
    p = sub.add_parser("record", help="record an identification run to a bag",
                       description="Run engine, excitation and recorder in lockstep in one "
                                   "process, as fast as the machine allows.")
    p.add_argument("--out", required=True, type=Path, help="bag directory to create")
    p.add_argument("--duration", required=True, type=float, help="engine time, s")
    p.add_argument("--seed", type=int, default=0, help="excitation (and noise) seed")
    p.add_argument("--signal", default="aprbs", choices=("aprbs", "prbs", "steps", "chirp"))
    p.add_argument("--noise", action="store_true",
                   help="add the realistic measurement noise of the sample bags")
    p.add_argument("--sample-time", type=float, default=0.1, help="Ts, s")
    p.add_argument("--low", type=float, default=0.1, help="lowest pump position")
    p.add_argument("--high", type=float, default=0.8, help="highest pump position")
    p.add_argument("--min-hold", type=float, default=0.5, help="shortest hold, s (aprbs/prbs)")
    p.add_argument("--max-hold", type=float, default=6.0, help="longest hold, s (aprbs/prbs)")
    # events: lossless too (the recorder stamps and acks by arrival), about twice as fast
    p.add_argument("--executor", default="events", choices=("single", "events"))
    add_force(p)
    p.set_defaults(func=guarded(run))


def check_args(args: argparse.Namespace) -> None:
    """Every option checked before the bag directory is created."""
    check_number("--duration", args.duration, lo=0.0, lo_open=True)
    check_number("--sample-time", args.sample_time, lo=0.0, hi=10.0, lo_open=True)
    check_number("--seed", args.seed, lo=0, hi=2**31 - 1)
    check_number("--low", args.low, lo=0.0, hi=1.0)
    check_number("--high", args.high, lo=0.0, hi=1.0)
    if not args.low < args.high:
        raise CommandError(f"--low ({args.low:g}) must be below --high ({args.high:g})")
    check_number("--min-hold", args.min_hold, lo=0.0, hi=3600.0, lo_open=True)
    check_number("--max-hold", args.max_hold, lo=0.0, hi=3600.0, lo_open=True)
    if args.min_hold > args.max_hold:
        raise CommandError("--min-hold must not exceed --max-hold")
    if round(args.duration / args.sample_time) + 1 > 10**8:
        raise CommandError("--duration / --sample-time gives over 10^8 samples")


def run(args: argparse.Namespace) -> int:
    """Record ``args.duration`` engine seconds to a new bag and print its summary.

    An existing ``args.out`` is refused unless ``--force``: a bag may be the only copy of
    a long run. The bag is written at ``args.out`` from the first message, so a killed
    run leaves it there for ``diesel-ros bag recover``; Ctrl-C stops the recording, closes
    the bag (what was recorded so far) and exits 130.
    """
    check_args(args)
    from diesel_ros.system.record import record

    n = round(args.duration / args.sample_time) + 1
    interrupted = 0
    with recording_directory(args.out, args.force) as bag, SafeInterrupt():
        try:
            record(bag, n, seed=args.seed, signal=args.signal, noise=args.noise,
                   sample_time=args.sample_time, executor=args.executor,
                   excitation={"low": args.low, "high": args.high,
                               "min_hold": args.min_hold, "max_hold": args.max_hold})
        except KeyboardInterrupt:
            interrupted = _recorded_samples(bag)
            if not interrupted:  # stopped before the first sample: nothing worth keeping
                shutil.rmtree(bag, ignore_errors=True)
                raise
    if interrupted:
        print(f"interrupted: bag closed at {args.out} ({interrupted} samples recorded)",
              file=sys.stderr)
        return 130
    from diesel_ros.bag import bag_info

    print(bag_info(args.out).format())
    return 0


def _recorded_samples(bag: Path) -> int:
    """Whole samples in the closed bag of an interrupted run (0: none, or unreadable)."""
    from diesel_ros.bag import BagError, read_signals

    try:
        return read_signals(bag).n_samples if bag.exists() else 0
    except BagError:
        return 0
