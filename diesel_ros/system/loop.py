"""The closed loop: engine, reference, a controller and an optional recorder.

:func:`loop_parameters` is the one place that turns a :class:`LoopSpec` into the
parameters of each node; ``diesel-ros loop`` and ``sweep`` (one process, lockstep, through
:func:`run_loop`), ``diesel-ros loop --processes`` (one process per node, see
:mod:`diesel_ros.system.processes`) and ``launch/closed_loop.launch.py`` all start the loop
from it, so the three can never disagree on how the nodes are wired.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from enum import StrEnum
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from diesel_ros import topics
from diesel_ros.nodes.options import EngineMode, ExecutorKind, PlantKind
from diesel_ros.nodes.parameters import overrides
from diesel_ros.progress import Progress
from diesel_ros.signals.reference import ReferenceProfile, acceleration_profile
from diesel_ros.system.controllers import ControllerEntry, ControllerKind, controller_entry
from diesel_ros.system.probe import Probe
from diesel_ros.system.session import LocalSession

__all__ = [
    "LoopResult",
    "LoopSpec",
    "at_rest",
    "load_profile",
    "loop_parameters",
    "model_timing",
    "pump_for_speed",
    "run_loop",
]

#: Topics the loop's recorder writes: the engine's outputs, the command (asked for and
#: applied: they differ while the engine's watchdog limps home) and the references.
RECORDED = (*topics.ENGINE_OUTPUTS, topics.PUMP_POSITION, topics.APPLIED_PUMP_POSITION,
            topics.REFERENCE_SPEED, topics.REFERENCE_OPACITY)

#: d of the model when a loop runs without one (the baseline on the physics engine).
DEFAULT_DELAY = 4

@dataclass
class LoopSpec:
    """One closed-loop run; defaults are the paper's set-up at Ts = 0.1 s.

    ``controller``, ``plant``, ``mode`` and ``executor`` take their enums or the same
    words; an unknown one is refused here, when the spec is made, by name.
    """

    n_samples: int = 0  #: samples k = 0 .. n-1 (0: until stopped, as under ros2 launch)
    #: who drives the pump (a word is turned into its enum when the spec is made)
    controller: ControllerKind | str = ControllerKind.NEURAL
    plant: PlantKind | str = PlantKind.PHYSICS  #: what is behind the engine's topics
    model: Path | None = None  #: identified model (neural controller, neural plant)
    eta_op: float = 0.0
    opacity_weight: float = 10.0  #: the NMPC's weight of the opacity excess
    learning: bool = True
    weights: Path | None = None  #: controller directory to start from
    save_weights: Path | None = None  #: where the controller saves on close
    profile_file: str = ""
    repeat: bool = False  #: start the profile over (training passes)
    bag: Path | None = None  #: record the run here
    sample_time: float = 0.1
    initial_pump_position: float = 0.3
    delay: int = DEFAULT_DELAY  #: d of the model: the opacity preview of the reference node
    executor: ExecutorKind | str = ExecutorKind.SINGLE
    mode: EngineMode | str = EngineMode.LOCKSTEP  #: how the engine advances
    observers: int = 0  #: extra /engine/speed subscribers the engine waits for (probes)
    start_delay: float = 0.05  #: engine: wall s from "all matched" to sample 0
    controller_params: dict[str, object] = field(default_factory=dict)
    engine_params: dict[str, object] = field(default_factory=dict)  #: e.g. measurement noise
    label: str = "loop"

    def __post_init__(self) -> None:
        self.controller = controller_entry(self.controller).kind  # UnknownControllerError
        self.plant = _option(PlantKind, "plant", self.plant)
        self.mode = _option(EngineMode, "mode", self.mode)
        self.executor = _option(ExecutorKind, "executor", self.executor)

    @property
    def entry(self) -> ControllerEntry:
        """The registry entry of this loop's controller."""
        return controller_entry(self.controller)

    @property
    def controller_node(self) -> str:
        """Name (and executable) of the node that drives the pump position."""
        return self.entry.node


_E = TypeVar("_E", bound=StrEnum)


def _option(cls: type[_E], name: str, value: object) -> _E:
    try:
        return cls(str(value))
    except ValueError:
        allowed = ", ".join(m.value for m in cls)
        raise ValueError(f"{name} must be one of {allowed}, got {value!r}") from None


def loop_parameters(spec: LoopSpec) -> dict[str, dict[str, object]]:
    """Node name -> ROS parameters of that node, for the loop ``spec`` describes.

    Only what the spec decides is set; everything else keeps the node's default (or, under
    ros2 launch, its config/<node>.yaml). The engine waits for the controller, the
    recorder and ``spec.observers`` before it sends sample 0.
    """
    subscribers = 1 + (spec.bag is not None) + spec.observers
    # In lockstep the engine waits for the recorder's per-sample ack, so the bag holds
    # every sample however slow the disk (an EventsExecutor session gives callbacks no
    # source times: its recorder stamps and acks by arrival, diesel_ros.lockstep).
    ack = spec.bag is not None and spec.mode == EngineMode.LOCKSTEP
    params: dict[str, dict[str, object]] = {
        "reference": {"profile_file": spec.profile_file, "sample_time": spec.sample_time,
                      "opacity_lead": spec.delay, "repeat": spec.repeat},
        spec.controller_node: {**spec.entry.parameters(spec), **spec.controller_params},
        "engine": {"mode": str(spec.mode), "plant": str(spec.plant),
                   "model": str(spec.model or ""),
                   "max_samples": spec.n_samples, "sample_time": spec.sample_time,
                   "initial_pump_position": spec.initial_pump_position,
                   "wait_for_subscribers": subscribers, "start_delay": spec.start_delay,
                   "wait_for_clock_subscribers": 1 + (spec.bag is not None),
                   "executor": str(spec.executor), "wait_for_recorder": ack,
                   "wait_for_driver": True, **spec.engine_params},
    }
    if spec.bag is not None:
        params["recorder"] = {"output": str(spec.bag), "sample_time": spec.sample_time,
                              "topics": list(RECORDED), "acknowledge": ack,
                              "stamp": "publication",  # exact on either executor
                              "ack_topics": list(RECORDED)}
    return params


def model_timing(model: Path | str) -> tuple[int, float]:
    """(d, Ts) of an identified model directory, loaded (and so checked) with load_model.

    The reference node previews Op_ref by d samples and every node runs at Ts, so both
    come from the model the controller learns through, never from a second copy.
    """
    from diesel_ros.identification import load_model

    loaded = load_model(Path(model))
    return int(loaded.delay), float(loaded.sample_time)


@dataclass
class LoopResult:
    """What a lockstep run hands back: the signals and the controller's bookkeeping."""

    signals: dict[str, np.ndarray]
    criterion: list[float]  #: per-sample e_y^2 + eta e_z^2 of the neural controller
    rejected: int
    solve_ms: list[float] = field(default_factory=list)  #: the NMPC's per-sample solves
    solve_cpu_ms: list[float] = field(default_factory=list)  #: their CPU time


def run_loop(spec: LoopSpec) -> LoopResult:
    """Run ``spec.n_samples`` samples (k = 0 .. n-1) in one process; what the probe saw."""
    from diesel_ros.nodes.engine import EngineNode
    from diesel_ros.nodes.recorder import Recorder
    from diesel_ros.nodes.reference import ReferenceNode

    if spec.n_samples <= 0:
        raise ValueError("run_loop needs n_samples > 0")
    params = loop_parameters(_with_probe(spec))
    # One executor serves every node in turn: a sample is never stale in one process.
    params[spec.controller_node]["stale_periods"] = 10**6
    with LocalSession(spec.executor) as session:
        if "recorder" in params:
            session.add(Recorder, parameter_overrides=overrides(
                **params["recorder"], discovery_period=0.0))
        probe = session.add(Probe)
        session.add(ReferenceNode, parameter_overrides=overrides(**params["reference"]))
        ctrl = session.add(spec.entry.node_class(), parameter_overrides=overrides(
            **params[spec.controller_node]))
        engine = session.add(EngineNode, parameter_overrides=overrides(**params["engine"]))
        report = Progress(spec.label, spec.n_samples)
        session.spin_until(
            lambda: report(probe.samples_seen(spec.sample_time)) >= spec.n_samples,
            timeout=120.0 + spec.n_samples * 0.05, what=spec.label)
        session.drain()
        stats = ctrl.stats()
        return LoopResult(probe.signals(), stats.criterion,
                          stats.rejected + engine.rejected_commands,
                          stats.solve_ms, stats.solve_cpu_ms)


def _with_probe(spec: LoopSpec) -> LoopSpec:
    from dataclasses import replace

    return replace(spec, observers=spec.observers + 1)


def load_profile(path: str) -> ReferenceProfile:
    """The reference profile of a YAML file, or the paper's Fig. 11 accelerations."""
    return ReferenceProfile.from_yaml(path) if path else acceleration_profile()


def at_rest(profile: ReferenceProfile, kind: ControllerKind | str) -> dict[str, Any]:
    """LoopSpec fields that start a run at rest at the profile's first speed.

    The engine and the controller (the baseline's integrator, NN_U's initial law, the
    NMPC's T(-1)) both start from the pump position that holds that speed, so the first
    transient is the profile's own, not a settling of the plant.
    """
    start = controller_entry(kind).at_rest_parameter
    t0 = pump_for_speed(profile.speed(0), profile.sample_time)
    return {"initial_pump_position": t0, "controller_params": {start: t0}}


@functools.lru_cache(maxsize=32)
def pump_for_speed(speed_rpm: float, sample_time: float = 0.1) -> float:
    """The pump position whose steady state is ``speed_rpm`` on the physics engine."""
    from diesel_ros.engine import EngineConfig, VirtualEngine

    engine = VirtualEngine(EngineConfig(sample_time=sample_time))
    lo, hi = 0.0, 1.0
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        if engine.steady_state(mid).speed < speed_rpm:
            lo = mid
        else:
            hi = mid
    value = 0.5 * (lo + hi)
    return value if math.isfinite(value) else 0.3

