"""``diesel-ros record``: engine + excitation + recorder in one process, in lockstep."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from diesel_ros.cli._run import CommandError, Progress, drain, guarded
from diesel_ros.nodes import _common as c

#: Measurement noise of the shipped bags (standard deviations): speed 5 rpm, intake
#: pressure 1 kPa, airflow 1 % of reading, opacity 0.5 % absolute.
REALISTIC_NOISE = {"noise_speed": 5.0, "noise_intake_pressure": 1.0,
                   "noise_airflow_relative": 0.01, "noise_opacity": 0.5}


def register(sub: argparse._SubParsersAction) -> None:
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
    if not args.duration > 0 or not args.sample_time > 0:
        raise CommandError("--duration and --sample-time must be positive")
    if args.out.exists():
        raise CommandError(f"{args.out} exists; choose a new bag directory")
    n = round(args.duration / args.sample_time) + 1
    record(args.out, n, seed=args.seed, signal=args.signal, noise=args.noise,
           sample_time=args.sample_time, executor=args.executor,
           excitation={"low": args.low, "high": args.high, "min_hold": args.min_hold,
                       "max_hold": args.max_hold})
    from diesel_ros.bag import bag_info

    print(bag_info(args.out).format())
    return 0


def record(out: Path, n_samples: int, *, seed: int = 0, signal: str = "aprbs",
           noise: bool = False, sample_time: float = 0.1, executor: str = "single",
           excitation: dict[str, float] | None = None) -> None:
    """Record ``n_samples`` engine samples (k = 0 .. n-1) driven by an excitation."""
    from diesel_ros.nodes.engine import EngineNode
    from diesel_ros.nodes.excitation import ExcitationNode
    from diesel_ros.nodes.recorder import Recorder
    from diesel_ros.nodes.session import LocalSession

    engine_params: dict[str, object] = {"mode": "lockstep", "max_samples": n_samples,
                                        "sample_time": sample_time,
                                        "wait_for_subscribers": 2,  # recorder, excitation
                                        "start_delay": 0.05}
    if noise:
        engine_params.update(REALISTIC_NOISE, noise_seed=seed + 1000)
    started = time.monotonic()
    with LocalSession(executor) as session:
        recorder = session.add(Recorder, parameter_overrides=c.overrides(
            output=str(out), sample_time=sample_time, discovery_period=0.0))
        exc = session.add(ExcitationNode, parameter_overrides=c.overrides(
            signal=signal, seed=seed, sample_time=sample_time, **(excitation or {})))
        session.add(EngineNode, parameter_overrides=c.overrides(**engine_params))
        report = Progress("record", n_samples)
        session.spin_until(lambda: report(exc.k) >= n_samples,
                           timeout=60.0 + n_samples * 0.05, what="recording")
        drain(session)
        recorder.close()
    print(f"recorded {n_samples} samples ({(n_samples - 1) * sample_time:.1f} s of engine "
          f"time) in {time.monotonic() - started:.1f} s", flush=True)
