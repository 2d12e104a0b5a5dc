"""Run a user's node in lockstep against the diesel_ros engine, in one process.

:func:`run_against_engine` builds a :class:`~diesel_ros.system.session.LocalSession` on a
localhost-only DDS domain of this process's own, adds the engine (``plant="physics"``, the
virtual engine, or ``plant="neural"``, an identified model), the reference node, a
recorder of its own and *your* node, spins them on one executor until the engine has
published ``n_samples`` samples and your node has answered each of them, and hands back a
:class:`LoopRun`: the signals as numpy arrays of length ``n_samples`` and the closed-loop
metrics of :func:`diesel_ros.control.closed_loop_metrics`.

The lockstep protocol (docs/INTERFACE.md): the engine publishes sample k as ``/clock`` =
k·Ts, then ``/engine/speed``, ``/engine/intake_pressure``, ``/engine/airflow``,
``/engine/fuel_flow``, ``/engine/opacity``; the reference node answers each ``/clock`` with
``/reference/speed`` = R_ref(k+1) and ``/reference/opacity`` = Op_ref(k+d); the engine then
waits for exactly one ``/engine/pump_position`` and advances one sample per command. A
node that never answers ends the run with :class:`LoopTimeoutError` naming what is
missing ("no /engine/pump_position after sample k"); a node that answers a sample more
than once (the engine then runs ahead of it) ends it with :class:`LockstepError`.
"""

from __future__ import annotations

import inspect
import os
import tempfile
import time
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from rclpy.node import Node

from diesel_ros import topics
from diesel_ros.nodes.parameters import overrides
from diesel_ros.signals.reference import ReferenceProfile, acceleration_profile
from diesel_ros.system.controllers import ControllerKind, controller_entry
from diesel_ros.system.loop import LoopSpec, load_profile, loop_parameters, pump_for_speed
from diesel_ros.system.probe import Probe
from diesel_ros.system.session import LocalSession, SessionTimeoutError

__all__ = [
    "SIGNALS",
    "LockstepError",
    "LoopRun",
    "LoopTimeoutError",
    "own_domain_id",
    "pump_for_speed",
    "run_against_engine",
    "spin_until",
]

#: Signals of a :class:`LoopRun`, each an array with one value per sample k.
SIGNALS = ("speed", "intake_pressure", "airflow", "fuel_flow", "opacity", "pump_position",
           "speed_ref", "opacity_ref", "reference_speed", "reference_opacity")

#: Engine parameters the harness sets itself (the rest pass through ``**engine_params``).
_OWNED = ("mode", "plant", "model", "max_samples", "wait_for_subscribers", "start_delay",
          "wait_for_recorder", "wait_for_clock_subscribers", "wait_for_driver")
#: /clock subscribers the engine waits for: the reference node and the harness's recorder.
_CLOCK_SUBSCRIBERS = 2
_RECORDED = (*topics.ENGINE_OUTPUTS, topics.PUMP_POSITION, topics.REFERENCE_SPEED,
             topics.REFERENCE_OPACITY)

_domain: int | None = None


class LoopTimeoutError(SessionTimeoutError):
    """The loop made no progress for ``timeout`` wall seconds; the message says what is missing."""


class LockstepError(RuntimeError):
    """The node broke the lockstep protocol: more than one pump command for an engine sample."""


def own_domain_id() -> int:
    """The DDS domain of this process's diesel_ros tests, claimed (locked) on first use.

    DDS is restricted to this host (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``). When the
    process runs under ``python -m diesel_ros.ros_env -- ...`` (the project's Makefile),
    the domain that wrapper locked is used; otherwise a free id is locked for the life of
    the process (:func:`diesel_ros.ros_env.claim_domain_id`), whatever ``ROS_DOMAIN_ID``
    your shell has, so a test never talks to a live robot or a parallel run. A domain on
    which nodes or topics of someone else show up within 0.5 s (a system that does not take
    these locks) is skipped for the next free one.
    ``os.environ["ROS_DOMAIN_ID"]`` is left as it was; use the ``diesel_env`` fixture for
    the environment of a node you start as a subprocess.
    """
    global _domain
    if _domain is None:
        from diesel_ros.ros_env import claim_domain_id, localhost_environment

        localhost_environment(claim=False)
        locked = os.environ.get("DIESEL_ROS_DOMAIN_LOCKED")
        candidate = (int(locked) if locked and locked == os.environ.get("ROS_DOMAIN_ID")
                     else claim_domain_id())
        for _ in range(20):
            if _domain_is_quiet(candidate):
                break
            # Someone who does not take the locks (a ros2 launch, a robot) is on it: the
            # lock on that id stays held, so the next claim skips it.
            candidate = claim_domain_id()
        else:
            raise RuntimeError("no quiet ROS domain id found (20 tried)")
        _domain = candidate
    return _domain


def _domain_is_quiet(domain: int, wait: float = 0.5) -> bool:
    """No node nor topic of anyone else shows up on ``domain`` within ``wait`` s."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    try:
        node = Node("diesel_testing_domain_check", context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        own = {"/rosout", "/parameter_events"}

        def busy() -> bool:
            names = set(node.get_node_names()) - {node.get_name()}
            return bool(names) or any(t not in own for t, _ in node.get_topic_names_and_types())

        found = spin_until(executor, busy, wait)
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        return not found
    finally:
        rclpy.shutdown(context=context)


@contextmanager
def _domain_environment(domain: int) -> Iterator[None]:
    """``ROS_DOMAIN_ID`` = ``domain`` while a :class:`LocalSession` initialises rclpy."""
    before = os.environ.get("ROS_DOMAIN_ID")
    os.environ["ROS_DOMAIN_ID"] = str(domain)
    try:
        yield
    finally:
        if before is None:
            os.environ.pop("ROS_DOMAIN_ID", None)
        else:
            os.environ["ROS_DOMAIN_ID"] = before


def spin_until(executor: Any, predicate: Callable[[], bool], timeout: float = 10.0) -> bool:
    """Spin ``executor`` until ``predicate()`` holds (True) or ``timeout`` s pass (False)."""
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            return False
        executor.spin_once(timeout_sec=0.01)
    return True


@dataclass(frozen=True)
class LoopRun:
    """What :func:`run_against_engine` hands back; every signal has ``n_samples`` values.

    Index k is sample k (sim time k·Ts): ``speed`` (rpm), ``intake_pressure`` (kPa,
    absolute), ``airflow`` and ``fuel_flow`` (kg/s), ``opacity`` (%) are the engine's
    outputs of sample k; ``pump_position`` is your node's answer to sample k, T(k), held
    by the engine over [k, k+1] (0..1); ``speed_ref`` and ``opacity_ref`` are R_ref(k)
    (rpm) and Op_ref(k) (%) of the profile, the values the metrics compare against;
    ``reference_speed`` and ``reference_opacity`` are what the reference node published
    at sample k, the previews R_ref(k+1) and Op_ref(k+d).
    """

    speed: np.ndarray
    intake_pressure: np.ndarray
    airflow: np.ndarray
    fuel_flow: np.ndarray
    opacity: np.ndarray
    pump_position: np.ndarray
    speed_ref: np.ndarray
    opacity_ref: np.ndarray
    reference_speed: np.ndarray
    reference_opacity: np.ndarray
    #: speed_rmse, speed_rmse_transient (rpm), opacity_peak (%), opacity_excess (%·s)
    metrics: dict[str, float]
    sample_time: float  #: Ts, s
    delay: int  #: d, the opacity preview of the reference node, samples
    initial_pump_position: float  #: T the engine held before sample 0
    rejected: int  #: pump commands the engine rejected (NaN, inf, outside [0, 1])
    wall_time: float  #: wall seconds from the first sample to the last answer
    profile: ReferenceProfile = field(repr=False)
    node: Node | None = field(default=None, repr=False)  #: your node (destroyed; read state)

    @property
    def n_samples(self) -> int:
        """Samples of the run, k = 0 .. n_samples-1."""
        return len(self.speed)

    @property
    def time(self) -> np.ndarray:
        """Sim time of each sample, k·Ts, s."""
        return np.arange(self.n_samples) * self.sample_time

    @property
    def signals(self) -> dict[str, np.ndarray]:
        """Signal name -> array (the names of :data:`SIGNALS`)."""
        return {name: getattr(self, name) for name in SIGNALS}


class _Recorder(Probe):
    """The loop's probe, watching every topic the run hands back."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(_RECORDED, "diesel_testing_recorder", **kwargs)

    def sent(self, sample_time: float) -> int:
        """Engine samples whose /clock arrived (k = 0 .. result-1)."""
        return round(self.stamps[-1] * 1e-9 / sample_time) + 1 if self.stamps else 0

    def count(self, topic: str) -> int:
        return len(self.values[topic])

    def tail(self, topic: str, n: int) -> np.ndarray:
        return np.asarray(self.values[topic][-n:], dtype=float)


def _build_node(factory: Callable[..., Node], context: Any,
                params: Mapping[str, Any] | None) -> Node:
    """Call a Node class / factory with ``context=`` (and parameters), or ``factory(context)``."""
    if isinstance(factory, type) or params:
        values = {"use_sim_time": True, **(params or {})}
        return factory(context=context, parameter_overrides=overrides(**values))
    try:
        inspect.signature(factory).bind(context=context)
    except (TypeError, ValueError):
        return factory(context)
    return factory(context=context)


def _check_engine_params(engine_params: Mapping[str, Any]) -> None:
    for name in engine_params:
        if name in _OWNED:
            raise TypeError(f"engine parameter '{name}' is set by run_against_engine")


def _check_declared(engine: Node, engine_params: Mapping[str, Any]) -> None:
    """A parameter the engine did not declare would be ignored silently: refuse it."""
    unknown = sorted(name for name in engine_params if not engine.has_parameter(name))
    if unknown:
        declared = sorted(n for n in engine.get_parameters_by_prefix("") if n not in _OWNED)
        raise TypeError(f"unknown engine parameter(s) {unknown}; the engine has {declared}")


def _profile_file(profile: str | Path | ReferenceProfile | None, tmp: Path) -> str:
    if profile is None:
        return ""
    if isinstance(profile, ReferenceProfile):
        import yaml

        path = tmp / "profile.yaml"
        path.write_text(yaml.safe_dump(profile.as_dict()))
        return str(path)
    return str(profile)


def run_against_engine(
    node_factory: Callable[..., Node] | str,
    n_samples: int,
    plant: str = "physics",
    model: str | Path | None = None,
    profile: str | Path | ReferenceProfile | None = None,
    *,
    node_params: Mapping[str, Any] | None = None,
    timeout: float = 10.0,
    executor: str = "single",
    **engine_params: Any,
) -> LoopRun:
    """Run your node in lockstep with the engine and the reference for ``n_samples`` samples.

    Args:
        node_factory: your node: an rclpy ``Node`` subclass (or a factory) called as
            ``node_factory(context=ctx, parameter_overrides=[...])``, like the diesel_ros
            nodes, or a ready-made callable ``(context) -> Node``. It must publish one
            ``/engine/pump_position`` (std_msgs/Float64, 0..1) per engine sample. Or the
            name of a controller of diesel_ros (``"baseline"``, ``"neural"``, ``"nmpc"``:
            :mod:`diesel_ros.system.controllers`), started at rest as ``diesel-ros loop``
            starts it (and, when it needs a model and none is given, on the shipped one),
            to compare yours against it on the same run.
        n_samples: samples k = 0 .. n_samples-1 to run.
        plant: ``"physics"`` (the virtual engine, docs/ENGINE.md) or ``"neural"`` (the
            identified model in ``model``).
        model: identified model directory (``diesel-ros identify --out``); needed for the
            neural plant. With a model, Ts and d come from its model.json.
        profile: reference profile: a YAML file (config/profiles/), a
            :class:`~diesel_ros.signals.reference.ReferenceProfile`, or None for the
            paper's Fig. 11 accelerations (1000 -> 1600 -> 2000 rpm, 16 s; the last value
            holds after the end).
        node_params: ROS parameters of your node (only for a class or factory that takes
            ``parameter_overrides``); ``use_sim_time`` is true, as for every diesel_ros node.
        timeout: wall seconds without progress (no new sample, no new command) before
            :class:`LoopTimeoutError`.
        executor: ``"single"`` (SingleThreadedExecutor) or ``"events"`` (EventsExecutor).
        **engine_params: engine node parameters (docs/INTERFACE.md), e.g. ``load_c=0.02``,
            ``noise_speed=5.0``, ``initial_pump_position=0.3``.
            By default the engine starts at rest at the profile's first speed (the pump
            position that holds it on the physics engine, :func:`pump_for_speed`).

    Returns:
        The :class:`LoopRun`: signals, metrics, Ts, d and your (destroyed) node.

    Raises:
        LoopTimeoutError: the loop stalled; the message names what is missing.
        LockstepError: your node sent more commands than there were samples.
        TypeError: an unknown engine parameter.
        UnknownControllerError: ``node_factory`` names no controller of diesel_ros.
    """
    kind = controller_entry(node_factory).kind if isinstance(node_factory, str) else None
    if kind is not None and model is None and controller_entry(kind).needs_model:
        from diesel_ros.share import default_model

        model = default_model()
    if n_samples <= 0:
        raise ValueError("n_samples must be > 0")
    if plant == "neural" and model is None:
        raise ValueError("plant='neural' needs model=MODEL_DIR (from `diesel-ros identify`)")
    _check_engine_params(engine_params)
    with tempfile.TemporaryDirectory(prefix="diesel_testing_") as tmp:
        profile_file = _profile_file(profile, Path(tmp))
        loaded = load_profile(profile_file)
        sample_time, delay = float(loaded.sample_time), 4
        if model is not None:
            from diesel_ros.system.loop import model_timing

            delay, sample_time = model_timing(model)
            if not profile_file:  # the reference node samples Fig. 11 at the model's Ts
                loaded = acceleration_profile(sample_time=sample_time)
        initial = engine_params.pop("initial_pump_position",
                                    pump_for_speed(loaded.speed(0), sample_time))
        spec = LoopSpec(n_samples=n_samples, controller=kind or ControllerKind.BASELINE,
                        plant=plant, model=Path(model) if model is not None else None,
                        profile_file=profile_file, sample_time=sample_time,
                        initial_pump_position=float(initial), delay=delay, executor=executor)
        params = loop_parameters(spec)
        if kind is not None:  # one of ours: its class, its loop parameters, at rest
            entry = spec.entry
            node_params = {**params[entry.node], entry.at_rest_parameter: float(initial),
                           "stale_periods": 10**6, **(node_params or {})}
            node_factory = entry.node_class()
        assert not isinstance(node_factory, str)
        return _run(spec, params, loaded, node_factory, node_params, timeout, engine_params)


def _run(spec: LoopSpec, params: dict[str, dict[str, object]], profile: ReferenceProfile,
         node_factory: Callable[..., Node], node_params: Mapping[str, Any] | None,
         timeout: float, engine_params: dict[str, Any]) -> LoopRun:
    from diesel_ros.nodes.engine import EngineNode
    from diesel_ros.nodes.reference import ReferenceNode

    n = spec.n_samples
    with _domain_environment(own_domain_id()):
        session = LocalSession(spec.executor)
    with session:
        recorder = session.add(_Recorder)
        session.add(ReferenceNode, parameter_overrides=overrides(**params["reference"]))
        user = session.add_node(_build_node(node_factory, session.context, node_params))
        listens = any(s.topic_name == topics.SPEED for s in user.subscriptions)
        engine_values = {**params["engine"], **engine_params,
                         "wait_for_subscribers": 1 + int(listens),
                         "wait_for_clock_subscribers": _CLOCK_SUBSCRIBERS}
        engine_values.pop("wait_for_recorder", None)
        engine = session.add(EngineNode, parameter_overrides=overrides(**engine_values))
        _check_declared(engine, engine_params)
        started = _spin(session, recorder, engine, spec, timeout, listens)
        session.drain()
        wall = time.monotonic() - started
        commands = recorder.count(topics.PUMP_POSITION)
        if commands > n:
            drivers = engine.count_publishers(topics.PUMP_POSITION)
            others = (f"; {drivers - 1} other publisher(s) of it on this domain"
                      if drivers > 1 else "")
            raise LockstepError(
                f"{commands} /engine/pump_position commands for {n} engine samples{others}: "
                "the engine advances one sample per command, so answer each sample exactly "
                "once (gate on a new /engine/speed and /reference/speed, and do not answer "
                "before sample 0 arrives)")
        values = {topics.SIGNAL_OF_TOPIC[t]: recorder.tail(t, n) for t in _RECORDED}
        rejected = engine.rejected_commands
    return _result(values, spec, profile, rejected, wall, user)


def _spin(session: LocalSession, recorder: _Recorder, engine: Any, spec: LoopSpec,
          timeout: float, listens: bool) -> float:
    """Spin until every sample is answered; :class:`LoopTimeoutError` on a stall."""
    n, ts = spec.n_samples, spec.sample_time
    progress: tuple[int, int] = (-1, -1)
    last_change = started = time.monotonic()
    while True:
        sent = recorder.sent(ts)
        answered = recorder.count(topics.PUMP_POSITION)
        if sent >= n and answered >= n and all(
                recorder.count(t) >= len(recorder.stamps) for t in _RECORDED
                if t != topics.PUMP_POSITION):
            return started
        if (sent, answered) != progress:
            progress, last_change = (sent, answered), time.monotonic()
            if sent == 1 and answered == 0:
                started = last_change
        elif time.monotonic() - last_change > timeout:
            session.drain()  # what is already on its way (a re-sent sample 0's references)
            raise LoopTimeoutError(_stall_message(recorder, engine, spec, timeout, listens))
        session.executor.spin_once(timeout_sec=0.01)


def _stall_message(recorder: _Recorder, engine: Any, spec: LoopSpec, timeout: float,
                   listens: bool) -> str:
    ts = spec.sample_time
    sent = recorder.sent(ts)
    answered = recorder.count(topics.PUMP_POSITION)
    waited = f"in {timeout:g} s"
    if sent == 0:
        drivers = engine.count_publishers(topics.PUMP_POSITION)
        listeners, clocks = engine.subscriber_counts()
        return (f"the engine sent no sample {waited}: it waits for a /engine/pump_position "
                f"publisher (found {drivers}), {1 + int(listens)} /engine/speed "
                f"subscribers (found {listeners}) and {_CLOCK_SUBSCRIBERS} /clock "
                f"subscribers (found {clocks})")
    k = sent - 1
    for topic in (topics.REFERENCE_SPEED, topics.REFERENCE_OPACITY):
        if recorder.count(topic) < len(recorder.stamps):
            return f"no {topic} for sample {k} {waited} (the reference node stalled)"
    if answered < sent:
        return (f"no /engine/pump_position after sample {k} (t = {k * ts:g} s) {waited}: "
                f"the engine waits for one command per sample; your node answered "
                f"{answered} of {sent} samples")
    return f"the engine did not advance past sample {k} {waited} ({answered} commands)"


def _result(values: dict[str, np.ndarray], spec: LoopSpec, profile: ReferenceProfile,
            rejected: int, wall: float, node: Node) -> LoopRun:
    from diesel_ros.control import closed_loop_metrics

    n, ts = spec.n_samples, spec.sample_time
    signals = {
        "speed": values["speed"], "intake_pressure": values["intake_pressure"],
        "airflow": values["airflow"], "fuel_flow": values["fuel_flow"],
        "opacity": values["opacity"], "pump_position": values["pump_position"],
        "speed_ref": profile.speed_array(n), "opacity_ref": profile.opacity_array(n),
        "reference_speed": values["reference_speed"],
        "reference_opacity": values["reference_opacity"],
    }
    return LoopRun(**signals, metrics=closed_loop_metrics(signals, ts), sample_time=ts,
                   delay=spec.delay, initial_pump_position=spec.initial_pump_position,
                   rejected=rejected, wall_time=wall, profile=profile, node=node)
