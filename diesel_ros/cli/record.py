"""``diesel-ros record``: engine + excitation + recorder in one process, in lockstep."""

from __future__ import annotations

import argparse
from pathlib import Path

from diesel_ros.cli._run import CommandError, guarded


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
    p.add_argument("--executor", default="single", choices=("single", "events"))
    p.set_defaults(func=guarded(run))


def run(args: argparse.Namespace) -> int:
    """Record ``args.duration`` engine seconds to a new bag and print its summary.

    An existing ``args.out`` is refused rather than overwritten: a bag may be the only
    copy of a long run.
    """
    if not args.duration > 0 or not args.sample_time > 0:
        raise CommandError("--duration and --sample-time must be positive")
    if args.out.exists():
        raise CommandError(f"{args.out} exists; choose a new bag directory")
    from diesel_ros.system.record import record

    n = round(args.duration / args.sample_time) + 1
    record(args.out, n, seed=args.seed, signal=args.signal, noise=args.noise,
           sample_time=args.sample_time, executor=args.executor,
           excitation={"low": args.low, "high": args.high, "min_hold": args.min_hold,
                       "max_hold": args.max_hold})
    from diesel_ros.bag import bag_info

    print(bag_info(args.out).format())
    return 0
