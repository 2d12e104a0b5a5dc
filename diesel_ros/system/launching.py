"""What the launch files need from Python: launch-argument strings to loop specs.

Kept here, not in the launch files, so that the tests (which run without ros2 launch)
check the very code ``ros2 launch`` runs, and so that a launch argument means the same as
the ``diesel-ros loop`` option of the same name.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

from diesel_ros.nodes.options import EngineMode, PlantKind, ReplayMode
from diesel_ros.system.controllers import (
    CONTROLLERS,
    ControllerKind,
    UnknownControllerError,
    controller_entry,
)
from diesel_ros.system.loop import DEFAULT_DELAY, LoopSpec, loop_parameters, model_timing
from diesel_ros.system.share import default_model

__all__ = [
    "CLOSED_LOOP_ARGUMENTS",
    "RECORD_ARGUMENTS",
    "REPLAY_ARGUMENTS",
    "LaunchArgumentError",
    "closed_loop_parameters",
    "closed_loop_spec",
    "node_environment",
    "parse_bool",
    "record_parameters",
    "replay_parameters",
]

#: name -> (default, description) of closed_loop.launch.py's arguments.
CLOSED_LOOP_ARGUMENTS: dict[str, tuple[str, str]] = {
    "model": ("", "identified model directory ('': the default model shipped in the package)"),
    "controller": ("neural", "who drives the pump: " + "; ".join(
        f"{k} ({e.description})" for k, e in CONTROLLERS.items())),
    "plant": ("physics", "engine plant: physics (virtual engine) or neural (the model)"),
    "mode": ("realtime", "engine pacing: realtime (one sample per Ts) or lockstep"),
    "eta_op": ("0.2", "opacity weighting eta_Op of the neural controller (settable live)"),
    "opacity_weight": ("10.0", "the nmpc's weight of the opacity excess (settable live)"),
    "learning": ("true", "update the neural controller's weights online (eq. (21))"),
    "weights": ("", "controller directory to start from ('': a fresh network)"),
    "save_weights": ("", "controller directory to save the weights to at the end"),
    "profile": ("", "reference profile YAML ('': the accelerations of the paper's Fig. 11)"),
    "repeat": ("false", "start the reference profile over at its end"),
    "bag": ("", "bag directory to record to ('': rosbag2_<date>-<time>)"),
}

#: name -> (default, description) of record.launch.py's arguments.
RECORD_ARGUMENTS: dict[str, tuple[str, str]] = {
    "bag": ("", "bag directory to create ('': rosbag2_<date>-<time>)"),
    "duration": ("600", "engine time to record, s (the engine then stops stepping)"),
    "mode": ("lockstep", "engine pacing: lockstep (as fast as the recorder allows) or realtime"),
    "signal": ("aprbs", "excitation signal: aprbs, prbs, steps or chirp"),
    "seed": ("0", "seed of the excitation (and of the noise)"),
    "low": ("0.1", "lowest pump position of the excitation"),
    "high": ("0.8", "highest pump position of the excitation"),
    "noise": ("false", "add the measurement noise of the sample bags"),
}

#: name -> (default, description) of replay.launch.py's arguments.
REPLAY_ARGUMENTS: dict[str, tuple[str, str]] = {
    "bag": ("", "bag to replay (required): its engine outputs drive the controller"),
    "controller": ("neural", "controller fed by the bag: neural or baseline"),
    "model": ("", "identified model for the neural controller ('': the shipped default)"),
    "eta_op": ("0.2", "opacity weighting eta_Op of the neural controller"),
    "learning": ("false", "let the neural controller learn from the replayed samples"),
    "profile": ("", "reference profile YAML ('': the accelerations of the paper's Fig. 11)"),
    "mode": ("lockstep", "lockstep: the next sample when the controller answered (lossless); "
                         "timed: the recorded timing divided by rate"),
    "rate": ("1.0", "replay speed-up in timed mode"),
    "out": ("", "bag to record the replay and the controller's commands to ('': none)"),
}


class LaunchArgumentError(ValueError):
    """A launch argument has a value the loop cannot run with."""


def _default_bag(text: str) -> Path:
    return Path(text or time.strftime("rosbag2_%Y_%m_%d-%H_%M_%S"))


def _number(name: str, text: str, lo: float, hi: float) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and lo <= value <= hi):
        raise LaunchArgumentError(f"{name} must be a number in [{lo}, {hi}], got {text!r}")
    return value


def parse_bool(name: str, text: str) -> bool:
    """A launch boolean: true/false (any case), 1/0."""
    value = text.strip().lower()
    if value in ("true", "1"):
        return True
    if value in ("false", "0"):
        return False
    raise LaunchArgumentError(f"{name} must be true or false, got {text!r}")


def _choice(name: str, text: str, choices: tuple[str, ...]) -> str:
    if text not in choices:
        allowed = [str(c) for c in choices]
        raise LaunchArgumentError(f"{name} must be one of {allowed}, got {text!r}")
    return text


def _controller(text: str, allowed: tuple[ControllerKind, ...] | None = None) -> ControllerKind:
    """The controller kind of the registry that ``text`` names (and ``allowed`` admits)."""
    try:
        kind = controller_entry(text).kind
    except UnknownControllerError as exc:
        raise LaunchArgumentError(f"controller: {exc}") from None
    if allowed is not None and kind not in allowed:
        raise LaunchArgumentError(
            f"controller must be one of {[k.value for k in allowed]}, got {text!r}")
    return kind


def _eta(text: str) -> float:
    return _number("eta_op", text, 0.0, 1e6)


def _model(text: str, needed: bool) -> Path | None:
    """The model directory named, else the shipped default; None if neither is needed."""
    model = Path(text) if text else default_model()
    if (model / "model.json").is_file():
        return model
    if needed:
        raise LaunchArgumentError(f"model {model} is not a model directory (no model.json)")
    return None


def closed_loop_spec(values: dict[str, str]) -> LoopSpec:
    """The :class:`LoopSpec` of closed_loop.launch.py's argument values (all strings)."""
    controller = _controller(values["controller"])
    plant = PlantKind(_choice("plant", values["plant"], tuple(PlantKind)))
    model = _model(values["model"], needed=controller_entry(controller).needs_model
                   or plant is PlantKind.NEURAL)
    delay, sample_time = model_timing(model) if model is not None else (DEFAULT_DELAY, 0.1)
    return LoopSpec(
        controller=controller, plant=plant, model=model,
        mode=EngineMode(_choice("mode", values["mode"], tuple(EngineMode))),
        eta_op=_eta(values["eta_op"]), learning=parse_bool("learning", values["learning"]),
        opacity_weight=_number("opacity_weight", values.get("opacity_weight", "10.0"), 0.0, 1e6),
        weights=Path(values["weights"]) if values["weights"] else None,
        save_weights=Path(values["save_weights"]) if values["save_weights"] else None,
        profile_file=values["profile"], repeat=parse_bool("repeat", values["repeat"]),
        # no fixed start delay: a realtime engine starts its clock at the driver's first
        # answer to sample 0 (nodes/engine.py, RealtimePacing), however long it loads
        bag=_default_bag(values["bag"]), delay=delay, sample_time=sample_time)


def closed_loop_parameters(values: dict[str, str]) -> dict[str, dict[str, object]]:
    """Node name -> parameters of closed_loop.launch.py (through :func:`loop_parameters`)."""
    return loop_parameters(closed_loop_spec(values))


def node_environment(parameters: dict[str, dict[str, object]]) -> dict[str, dict[str, str]]:
    """Node name -> environment variables its process gets on top of the launch's own.

    A realtime loop leaves each sample 100 ms of wall time, and the neural controller's
    numpy reference takes a fraction of a millisecond of it (test_control_kernels.py
    checks that it gives the kernels' commands to round-off). Its compiled kernels save
    nothing there but cost over a second of CPU between the launch and the loop running:
    numba's import, then its on-disk cache loaded at the first sample, while the other
    nodes start on the same two cores. So a realtime loop's controller runs the
    reference (``DIESEL_ROS_JIT=0``), as the realtime engine integrates interpreted; a
    lockstep loop, which runs as fast as the nodes go, keeps the kernels.
    """
    engine = parameters.get("engine", {})
    if engine.get("mode") != str(EngineMode.REALTIME):
        return {}
    return {name: {"DIESEL_ROS_JIT": "0"} for name in parameters if name == "controller"}


def record_parameters(values: dict[str, str]) -> dict[str, dict[str, object]]:
    """Node name -> parameters of record.launch.py (engine, excitation, recorder)."""
    from diesel_ros.system.record import REALISTIC_NOISE

    mode = _choice("mode", values["mode"], tuple(EngineMode))
    duration = _number("duration", values["duration"], 0.1, 1e7)
    seed = int(_number("seed", values["seed"], 0, 2**31 - 1))
    lockstep = mode == "lockstep"
    engine: dict[str, object] = {
        "mode": mode, "max_samples": round(duration / 0.1) + 1, "wait_for_subscribers": 2,
        "wait_for_clock_subscribers": 1, "wait_for_recorder": lockstep}
    if parse_bool("noise", values["noise"]):
        engine.update(REALISTIC_NOISE, noise_seed=seed + 1000)
    return {
        "recorder": {"output": str(_default_bag(values["bag"])), "acknowledge": lockstep},
        "excitation": {"signal": _choice("signal", values["signal"],
                                         ("aprbs", "prbs", "steps", "chirp")),
                       "seed": seed, "low": _number("low", values["low"], 0.0, 1.0),
                       "high": _number("high", values["high"], 0.0, 1.0)},
        "engine": engine,
    }


def replay_parameters(values: dict[str, str]) -> dict[str, dict[str, object]]:
    """Node name -> parameters of replay.launch.py (player, reference, a controller).

    The player replays the bag's engine outputs with its /clock, the reference node
    answers each replayed sample with its previews, and the controller computes the
    command it would have sent; the bag's own /engine/pump_position is not replayed, so
    the recorded commands (with ``out``) are the controller's.
    """
    from diesel_ros import topics

    if not values["bag"]:
        raise LaunchArgumentError("bag:=DIR is required: the bag to replay")
    controller = _controller(values["controller"],
                             (ControllerKind.NEURAL, ControllerKind.BASELINE))
    model = _model(values["model"], needed=controller_entry(controller).needs_model)
    delay, sample_time = model_timing(model) if model is not None else (DEFAULT_DELAY, 0.1)
    spec = LoopSpec(controller=controller, model=model, eta_op=_eta(values["eta_op"]),
                    learning=parse_bool("learning", values["learning"]),
                    profile_file=values["profile"], delay=delay, sample_time=sample_time,
                    bag=Path(values["out"]) if values["out"] else None)
    loop = loop_parameters(spec)
    params: dict[str, dict[str, object]] = {
        "player": {"bag": values["bag"],
                   "mode": _choice("mode", values["mode"],
                                   (ReplayMode.LOCKSTEP, ReplayMode.TIMED)),
                   "rate": _number("rate", values["rate"], 1e-3, 1e3),
                   "topics": list(topics.ENGINE_OUTPUTS), "publish_clock": True,
                   "pace_topic": topics.PUMP_POSITION},
        "reference": loop["reference"],
        spec.controller_node: loop[spec.controller_node],
    }
    if "recorder" in loop:
        params["recorder"] = {**loop["recorder"], "acknowledge": False}
    return params
