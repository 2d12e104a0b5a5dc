"""``diesel-ros pretrain``: NN_U pre-trained by DAgger on the NMPC, as a controller directory.

The directory is what the ``controller`` node loads with ``weights:=DIR`` (and what
``save_weights`` writes): the same node, the same topics, eta_Op still its live knob, and
eq. (21) refines the weights online when ``learning`` is true. ``diesel-ros compare``
pre-trains the same way (docs/COMPARE.md); the DAgger data set is cached by a hash of
what it depends on, so a second call with the same model and settings takes seconds.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from diesel_ros.cli._run import CommandError, add_force, check_number, check_output, guarded


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``pretrain`` sub-command to the ``diesel-ros`` parser."""
    p = sub.add_parser("pretrain", help="pre-train NN_U by DAgger on the NMPC (offline)",
                       description=__doc__)
    p.add_argument("--model", required=True, type=Path, help="identified model directory")
    p.add_argument("--eta-op", required=True, type=float,
                   help="eta_Op the network is pre-trained for (NMPC weight 3 x eta_Op)")
    p.add_argument("--out", required=True, type=Path, help="controller directory to write")
    p.add_argument("--profile", type=Path, default=None,
                   help="training profile YAML (default: compare's training profile)")
    p.add_argument("--random-profiles", type=int, default=8,
                   help="seeded random step-and-ramp profiles besides the training profile")
    p.add_argument("--rounds", type=int, default=2, help="DAgger rounds after the first fit")
    p.add_argument("--cache", type=Path, default=None,
                   help="DAgger data-set cache (default: compare's, in the user's cache)")
    add_force(p)
    p.set_defaults(func=guarded(run))


def run(args: argparse.Namespace) -> int:
    """Pre-train, write the controller directory, print what the fit reached."""
    from diesel_ros.control import ControllerConfig, NeuralController, save_controller
    from diesel_ros.control.direct_model import NeuralDirectModel
    from diesel_ros.control.network import NetworkConfig
    from diesel_ros.control.pretraining import PretrainConfig, apply, pretrained
    from diesel_ros.identification import load_model
    from diesel_ros.system.compare import (
        PRETRAIN_HIDDEN,
        TRAINING_PROFILE,
        CompareConfig,
        pretraining_cache,
        profile_directory,
    )
    from diesel_ros.system.loop import load_profile, pump_for_speed

    check_number("--eta-op", args.eta_op, lo=0.0)
    check_number("--random-profiles", args.random_profiles, lo=0, hi=1000)
    check_number("--rounds", args.rounds, lo=0, hi=100)
    check_output(args.out, args.force)
    if not (args.model / "model.json").is_file():
        raise CommandError(f"--model {args.model} is not a model directory (no model.json)")
    path = args.profile or profile_directory() / f"{TRAINING_PROFILE}.yaml"
    if not path.is_file():
        raise CommandError(f"--profile {path} not found")
    profile = load_profile(str(path))
    cache = pretraining_cache(CompareConfig(model=args.model, out=args.out,
                                            pretrain_cache=args.cache))
    config = ControllerConfig(
        network=NetworkConfig(inputs="extended", hidden=PRETRAIN_HIDDEN,
                              init_command=pump_for_speed(profile.speed(0),
                                                          profile.sample_time)),
        eta_op=float(args.eta_op))
    model = load_model(args.model)
    ctrl = NeuralController(NeuralDirectModel(model), config)
    result = pretrained(args.model.absolute(), float(args.eta_op), config, profile,
                        start_pump=pump_for_speed, cache=cache,
                        cfg=PretrainConfig(profiles=args.random_profiles, rounds=args.rounds))
    apply(ctrl, result)
    save_controller(ctrl, args.out)
    print(f"{args.out}: NN_U pre-trained for eta_Op {args.eta_op:g} on "
          f"{len(result.demos.commands)} NMPC-labelled samples, fit RMS "
          f"{result.fit_rms:.4f} pump units (cache {cache})")
    print(f"run it: ros2 run diesel_ros controller --ros-args -p weights:={args.out} "
          f"-p eta_op:={args.eta_op:g}")
    return 0
