"""``diesel-ros loop``: the closed loop of launch/closed_loop.launch.py without ros2 launch.

By default the nodes share one process and run in lockstep; ``--processes`` starts each
node as its own process (the installed executables, as ``ros2 run`` would), for users who
want the deployed topology, and watches /clock from here until the run is done.
"""

from __future__ import annotations

import argparse
import json
import signal
import subprocess
import sys
import time
from pathlib import Path

from diesel_ros.cli._loop import LoopSpec, at_rest, load_profile, run_loop
from diesel_ros.cli._run import CommandError, guarded


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("loop", help="run the closed loop (engine, reference, controller)",
                       description=__doc__)
    p.add_argument("--model", type=Path, default=None,
                   help="identified model (needed by the neural controller and plant)")
    p.add_argument("--controller", default="neural", choices=("neural", "baseline"))
    p.add_argument("--plant", default="physics", choices=("physics", "neural"))
    p.add_argument("--eta-op", type=float, default=0.2)
    p.add_argument("--no-learning", action="store_true", help="freeze the weights")
    p.add_argument("--weights", type=Path, default=None, help="controller directory to load")
    p.add_argument("--save-weights", type=Path, default=None)
    p.add_argument("--profile", default="", help="reference profile YAML (default: Fig. 11)")
    p.add_argument("--passes", type=int, default=1, help="times through the profile")
    p.add_argument("--bag", type=Path, default=None, help="record the run to this bag")
    p.add_argument("--processes", action="store_true", help="one process per node")
    p.set_defaults(func=guarded(run))


def run(args: argparse.Namespace) -> int:
    if (args.controller == "neural" or args.plant == "neural") and args.model is None:
        raise CommandError("--model is needed for the neural controller or plant")
    profile = load_profile(args.profile)
    delay = 4
    if args.model is not None:
        from diesel_ros.identification import load_model

        delay = int(load_model(args.model).delay)
    spec = LoopSpec(
        n_samples=profile.n_samples * max(args.passes, 1), controller=args.controller,
        plant=args.plant, model=args.model, eta_op=args.eta_op, learning=not args.no_learning,
        weights=args.weights, save_weights=args.save_weights, profile_file=args.profile,
        repeat=args.passes > 1, bag=args.bag, sample_time=profile.sample_time,
        delay=delay, **at_rest(profile, args.controller))
    signals = run_processes(spec) if args.processes else run_loop(spec).signals
    n = len(signals["speed"])
    from diesel_ros.control import closed_loop_metrics

    metrics = closed_loop_metrics(
        {"speed": signals["speed"], "opacity": signals["opacity"],
         "speed_ref": _repeated(profile.speed_array(), n),
         "opacity_ref": _repeated(profile.opacity_array(), n)}, profile.sample_time)
    print(json.dumps({"samples": n, **metrics}, indent=2))
    return 0


def _repeated(values: object, n: int) -> object:
    import numpy as np

    arr = np.asarray(values)
    return np.resize(arr, n)


def _exe(name: str) -> str:
    return str(Path(sys.prefix) / "lib" / "diesel_ros" / name)


def _args(**params: object) -> list[str]:
    out = ["--ros-args"]
    for key, value in params.items():
        text = str(value).lower() if isinstance(value, bool) else str(value)
        out += ["-p", f"{key}:={text or repr('')}"]  # '' is YAML's empty string
    return out


def run_processes(spec: LoopSpec, timeout: float = 60.0) -> dict:
    """Each node its own process; a probe here collects the samples until the last one."""
    from diesel_ros.cli._loop import Probe
    from diesel_ros.nodes.session import LocalSession

    ctrl: dict[str, object] = {"sample_time": spec.sample_time, **spec.controller_params}
    if spec.controller == "neural":
        ctrl.update(model=spec.model, eta_op=spec.eta_op, learning=spec.learning,
                    weights=spec.weights or "", save_weights=spec.save_weights or "")
    commands = [
        [_exe("reference"), *_args(profile_file=spec.profile_file or "",
                                   sample_time=spec.sample_time, opacity_lead=spec.delay,
                                   repeat=spec.repeat)],
        [_exe("controller" if spec.controller == "neural" else "baseline"), *_args(**ctrl)],
    ]
    subscribers = 2
    if spec.bag is not None:
        commands.insert(0, [_exe("recorder"), *_args(output=spec.bag,
                                                      sample_time=spec.sample_time)])
        subscribers += 1
    engine_cmd = [_exe("engine"), *_args(mode="lockstep", plant=spec.plant,
                                         model=spec.model or "", max_samples=spec.n_samples,
                                         sample_time=spec.sample_time,
                                         initial_pump_position=spec.initial_pump_position,
                                         wait_for_subscribers=subscribers, start_delay=1.0)]
    procs: list[subprocess.Popen[bytes]] = []
    try:
        with LocalSession() as session:
            probe = session.add(Probe)
            for cmd in commands:
                procs.append(subprocess.Popen(cmd))
            time.sleep(1.0)  # let the subscribers come up before the engine counts them
            procs.append(subprocess.Popen(engine_cmd))
            session.spin_until(lambda: probe.samples_seen(spec.sample_time) >= spec.n_samples or
                               any(p.poll() not in (None, 0) for p in procs),
                               timeout=timeout, what="multi-process loop")
            failed = [p.args[0] for p in procs if p.poll() not in (None, 0)]
            if failed:
                raise CommandError(f"node process(es) failed: {failed}")
            return probe.signals()
    finally:
        for p in reversed(procs):
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        for p in procs:
            try:
                p.wait(timeout=15)
            except subprocess.TimeoutExpired:
                p.kill()
