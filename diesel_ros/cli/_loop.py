"""The closed loop in one process: engine, reference, a controller, optional recorder.

``diesel-ros loop`` and ``diesel-ros sweep`` build it from the same nodes ``ros2 launch``
starts, on one executor in lockstep, and watch it with a probe that keeps every sample.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import Float64

from diesel_ros import topics
from diesel_ros.cli._run import Progress, drain
from diesel_ros.nodes import _common as c
from diesel_ros.nodes.session import LocalSession
from diesel_ros.signals.reference import ReferenceProfile, acceleration_profile

PROBED = (topics.SPEED, topics.INTAKE_PRESSURE, topics.AIRFLOW, topics.OPACITY)


@dataclass
class LoopSpec:
    """One closed-loop run; defaults are the paper's set-up at Ts = 0.1 s."""

    n_samples: int
    controller: str = "neural"  #: "neural" or "baseline"
    plant: str = "physics"  #: engine plant: "physics" or "neural"
    model: Path | None = None  #: identified model (neural controller, neural plant)
    eta_op: float = 0.0
    learning: bool = True
    weights: Path | None = None  #: controller directory to start from
    save_weights: Path | None = None  #: where the controller saves on close
    profile_file: str = ""
    repeat: bool = False  #: start the profile over (training passes)
    bag: Path | None = None  #: record the run here
    sample_time: float = 0.1
    initial_pump_position: float = 0.3
    delay: int = 4  #: d of the model: the opacity preview of the reference node
    executor: str = "single"
    controller_params: dict[str, object] = field(default_factory=dict)
    label: str = "loop"


class Probe(Node):
    """Keeps every engine sample, and the commands, in memory: an observer of the loop.

    Unlike a driver, an observer is not waited for, so it can lag several samples behind
    (in another process, above all): it keeps one list per topic, in DDS's per-topic
    order, and lines them up afterwards, rather than gating on complete samples. Lists
    are aligned at their ends (a late match loses only the first messages), and the
    repeats of sample 0 that the engine sends until the loop starts are dropped by their
    /clock stamps.
    """

    def __init__(self, **kwargs: object) -> None:
        super().__init__("loop_probe", **c.node_kwargs(kwargs))
        self.values: dict[str, list[float]] = {t: [] for t in (*PROBED, topics.PUMP_POSITION)}
        self.stamps: list[int] = []
        for topic, values in self.values.items():
            self.create_subscription(Float64, topic, lambda m, v=values: v.append(m.data),
                                     c.SAMPLE_QOS)
        self.create_subscription(
            ClockMsg, topics.CLOCK,
            lambda m: self.stamps.append(m.clock.sec * 1_000_000_000 + m.clock.nanosec),
            c.CLOCK_QOS)

    def samples_seen(self, sample_time: float) -> int:
        """Engine samples whose every output has arrived (k = 0 .. result-1)."""
        if not self.stamps:
            return 0
        sends = min(len(self.values[t]) for t in PROBED)
        behind = len(self.stamps) - sends  # /clock goes out first, outputs follow
        last = len(self.stamps) - 1 - max(behind, 0)
        return round(self.stamps[last] * 1e-9 / sample_time) + 1 if last >= 0 else 0

    def signals(self) -> dict[str, np.ndarray]:
        """Signal name -> array, one entry per engine sample."""
        m = min(len(self.stamps), *(len(self.values[t]) for t in PROBED))
        stamps = np.asarray(self.stamps[len(self.stamps) - m:])
        keep = np.ones(m, dtype=bool)
        keep[1:] = stamps[1:] != stamps[:-1]  # repeats of sample 0
        out = {topics.SIGNAL_OF_TOPIC[t]: np.asarray(self.values[t][len(self.values[t]) - m:])
               [keep] for t in PROBED}
        out["pump_position"] = np.asarray(self.values[topics.PUMP_POSITION], dtype=float)
        return out


@dataclass
class LoopResult:
    signals: dict[str, np.ndarray]
    criterion: list[float]  #: per-sample e_y^2 + eta e_z^2 of the neural controller
    rejected: int


def run_loop(spec: LoopSpec) -> LoopResult:
    """Run ``spec.n_samples`` samples (k = 0 .. n-1) and return what the probe saw."""
    from diesel_ros.nodes.baseline import BaselineNode
    from diesel_ros.nodes.controller import ControllerNode
    from diesel_ros.nodes.engine import EngineNode
    from diesel_ros.nodes.recorder import Recorder
    from diesel_ros.nodes.reference import ReferenceNode

    subscribers = 2  # the controller and the probe
    with LocalSession(spec.executor) as session:
        if spec.bag is not None:
            session.add(Recorder, parameter_overrides=c.overrides(
                output=str(spec.bag), sample_time=spec.sample_time, discovery_period=0.0,
                topics=[*topics.ENGINE_OUTPUTS, topics.PUMP_POSITION, topics.REFERENCE_SPEED,
                        topics.REFERENCE_OPACITY]))
            subscribers += 1
        probe = session.add(Probe)
        session.add(ReferenceNode, parameter_overrides=c.overrides(
            profile_file=spec.profile_file, sample_time=spec.sample_time,
            opacity_lead=spec.delay, repeat=spec.repeat))
        if spec.controller == "neural":
            params: dict[str, object] = {
                "model": str(spec.model), "eta_op": float(spec.eta_op),
                "learning": spec.learning, "sample_time": spec.sample_time,
                "weights": str(spec.weights or ""), "save_weights": str(spec.save_weights or ""),
                "stale_periods": 10**6, **spec.controller_params}
            ctrl = session.add(ControllerNode, parameter_overrides=c.overrides(**params))
        else:
            ctrl = session.add(BaselineNode, parameter_overrides=c.overrides(
                sample_time=spec.sample_time, **spec.controller_params))
        engine = session.add(EngineNode, parameter_overrides=c.overrides(
            mode="lockstep", plant=spec.plant, model=str(spec.model or ""),
            max_samples=spec.n_samples, sample_time=spec.sample_time,
            initial_pump_position=spec.initial_pump_position,
            wait_for_subscribers=subscribers, start_delay=0.05))
        report = Progress(spec.label, spec.n_samples)
        session.spin_until(
            lambda: report(probe.samples_seen(spec.sample_time)) >= spec.n_samples,
                           timeout=120.0 + spec.n_samples * 0.05, what=spec.label)
        drain(session)
        criterion = list(getattr(ctrl, "criterion", []))
        rejected = int(getattr(ctrl, "rejected", 0)) + engine.guard.rejected
        return LoopResult(probe.signals(), criterion, rejected)


def load_profile(path: str) -> ReferenceProfile:
    """The reference profile of a YAML file, or the paper's Fig. 11 accelerations."""
    return ReferenceProfile.from_yaml(path) if path else acceleration_profile()


def at_rest(profile: ReferenceProfile, controller: str) -> dict[str, object]:
    """LoopSpec fields that start a run at rest at the profile's first speed.

    The engine and the controller (the baseline's integrator, NN_U's initial law) both
    start from the pump position that holds that speed, so the first transient is the
    profile's own, not a settling of the plant.
    """
    t0 = pump_for_speed(profile.speed(0), profile.sample_time)
    start = "initial_integral" if controller == "baseline" else "network.init_command"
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
