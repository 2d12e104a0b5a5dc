"""``diesel-ros loop``: the closed loop of launch/closed_loop.launch.py without ros2 launch.

By default the nodes share one process and run in lockstep; ``--processes`` starts each
node as its own process (the installed executables, as ``ros2 run`` would), for users who
want the deployed topology, and watches /clock from here until the run is done.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import TYPE_CHECKING

from diesel_ros.cli._run import (
    METRIC_UNITS,
    CommandError,
    SafeInterrupt,
    add_force,
    check_number,
    check_output,
    guarded,
    recording_directory,
)
from diesel_ros.system.controllers import CONTROLLERS, controller_entry
from diesel_ros.system.loop import (
    DEFAULT_DELAY,
    LoopSpec,
    at_rest,
    load_profile,
    model_timing,
    run_loop,
)

if TYPE_CHECKING:
    import numpy as np


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``loop`` sub-command to the ``diesel-ros`` parser."""
    p = sub.add_parser("loop", help="run the closed loop (engine, reference, controller)",
                       description=__doc__)
    p.add_argument("--model", type=Path, default=None,
                   help="identified model (default: the model shipped in the package)")
    p.add_argument("--controller", default="neural", choices=[k.value for k in CONTROLLERS],
                   help="; ".join(f"{k}: {e.description}" for k, e in CONTROLLERS.items()))
    p.add_argument("--opacity-weight", type=float, default=10.0,
                   help="nmpc: weight of the opacity excess over Op_ref")
    p.add_argument("--plant", default="physics", choices=("physics", "neural"))
    p.add_argument("--eta-op", type=float, default=0.2)
    p.add_argument("--no-learning", action="store_true", help="freeze the weights")
    p.add_argument("--weights", type=Path, default=None, help="controller directory to load")
    p.add_argument("--save-weights", type=Path, default=None)
    p.add_argument("--profile", default="", help="reference profile YAML (default: Fig. 11)")
    p.add_argument("--passes", type=int, default=1, help="times through the profile")
    p.add_argument("--bag", type=Path, default=None, help="record the run to this bag")
    p.add_argument("--processes", action="store_true", help="one process per node")
    add_force(p)
    p.set_defaults(func=guarded(run))


def check_args(args: argparse.Namespace) -> None:
    """The options checked before any node starts or any bag directory is created."""
    check_number("--eta-op", args.eta_op, lo=0.0)
    check_number("--opacity-weight", args.opacity_weight, lo=0.0, hi=1e6)
    check_number("--passes", args.passes, lo=1, hi=10**6)
    if args.bag is not None:
        check_output(args.bag, args.force, "--bag")


def run(args: argparse.Namespace) -> int:
    """Run the closed loop over the profile and print its metrics as JSON.

    The neural controller and the neural plant need a model; without ``--model`` the one
    shipped in the package is used. The controller delay comes from that model, so the
    loop runs with the timing the model was identified with.
    """
    check_args(args)
    needs_model = controller_entry(args.controller).needs_model or args.plant == "neural"
    if needs_model and args.model is None:
        from diesel_ros.system.share import default_model

        try:
            args.model = default_model()
        except FileNotFoundError as exc:
            raise CommandError(f"no --model given and {exc}") from exc
    profile = load_profile(args.profile)
    delay = DEFAULT_DELAY if args.model is None else model_timing(args.model)[0]
    spec = LoopSpec(
        n_samples=profile.n_samples * args.passes, controller=args.controller,
        plant=args.plant, model=args.model, eta_op=args.eta_op, learning=not args.no_learning,
        opacity_weight=args.opacity_weight,
        weights=args.weights, save_weights=args.save_weights, profile_file=args.profile,
        repeat=args.passes > 1, bag=args.bag, sample_time=profile.sample_time,
        delay=delay, **at_rest(profile, args.controller))
    signals = _run(spec, args)
    n = len(signals["speed"])
    from diesel_ros.control import closed_loop_metrics

    metrics = closed_loop_metrics(
        {"speed": signals["speed"], "opacity": signals["opacity"],
         "speed_ref": _repeated(profile.speed_array(), n),
         "opacity_ref": _repeated(profile.opacity_array(), n)}, profile.sample_time)
    units = {k: METRIC_UNITS[k] for k in ("samples", *metrics) if k in METRIC_UNITS}
    print(json.dumps({"samples": n, **metrics, "units": units}, indent=2))
    return 0


def _run(spec: LoopSpec, args: argparse.Namespace) -> dict[str, np.ndarray]:
    """Run the loop; a ``--bag`` is written in place from the first message."""
    from dataclasses import replace

    with SafeInterrupt():
        if args.bag is None:
            return _run_processes(spec) if args.processes else run_loop(spec).signals
        with recording_directory(args.bag, args.force, option="--bag") as bag:
            spec = replace(spec, bag=bag)
            return _run_processes(spec) if args.processes else run_loop(spec).signals


def _repeated(values: object, n: int) -> np.ndarray:
    import numpy as np

    arr = np.asarray(values)
    return np.resize(arr, n)


def _run_processes(spec: LoopSpec) -> dict[str, np.ndarray]:
    from diesel_ros.system.processes import NodeProcessError, run_processes

    try:
        return run_processes(spec)
    except NodeProcessError as exc:
        raise CommandError(str(exc)) from exc
