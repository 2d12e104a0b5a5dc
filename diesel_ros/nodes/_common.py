"""Shared plumbing for the diesel_ros nodes: parameters with descriptors, QoS, main().

Every node file stays one screen long by leaving the repetitive ROS wiring here: how a
ranged parameter is declared, which QoS the sample topics use, and how an executable
starts, spins and ends quietly on Ctrl-C, SIGTERM or a launch shutdown.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

import rclpy
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
)
from rclpy._rclpy_pybind11 import RCLError
from rclpy.exceptions import ParameterException, ParameterUninitializedException
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

#: QoS of every per-sample topic: reliable, so lockstep never loses a sample, and deep
#: enough that a slow subscriber (the recorder) absorbs bursts without drops.
SAMPLE_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

#: QoS of /clock as rosgraph uses it for sim time.
CLOCK_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)


class ParameterError(ValueError):
    """A node parameter has a value the node cannot run with."""


def declare_float(
    node: Node, name: str, default: float, lo: float, hi: float, description: str
) -> float:
    """Declare a ranged double parameter; ROS itself rejects values outside [lo, hi]."""
    desc = ParameterDescriptor(
        description=description,
        type=ParameterType.PARAMETER_DOUBLE,
        floating_point_range=[FloatingPointRange(from_value=lo, to_value=hi, step=0.0)],
    )
    value = node.declare_parameter(name, float(default), desc).value
    return _checked_float(name, value, lo, hi)


def declare_int(
    node: Node, name: str, default: int, lo: int, hi: int, description: str
) -> int:
    """Declare a ranged integer parameter."""
    desc = ParameterDescriptor(
        description=description,
        type=ParameterType.PARAMETER_INTEGER,
        integer_range=[IntegerRange(from_value=lo, to_value=hi, step=1)],
    )
    value = node.declare_parameter(name, int(default), desc).value
    if not isinstance(value, int) or not lo <= value <= hi:
        raise ParameterError(
            f"parameter '{name}' must be an integer in [{lo}, {hi}], got {value!r}")
    return value


def declare_str(
    node: Node, name: str, default: str, description: str, choices: Sequence[str] | None = None
) -> str:
    """Declare a string parameter, optionally restricted to ``choices``."""
    text = description + (f" (one of: {', '.join(choices)})" if choices else "")
    desc = ParameterDescriptor(description=text, type=ParameterType.PARAMETER_STRING)
    value = node.declare_parameter(name, default, desc).value
    if not isinstance(value, str):
        raise ParameterError(f"parameter '{name}' must be a string, got {value!r}")
    if choices is not None and value not in choices:
        raise ParameterError(f"parameter '{name}' must be one of {list(choices)}, got {value!r}")
    return value


def declare_bool(node: Node, name: str, default: bool, description: str) -> bool:
    """Declare a boolean parameter."""
    desc = ParameterDescriptor(description=description, type=ParameterType.PARAMETER_BOOL)
    value = node.declare_parameter(name, bool(default), desc).value
    if not isinstance(value, bool):
        raise ParameterError(f"parameter '{name}' must be a boolean, got {value!r}")
    return value


def declare_str_list(node: Node, name: str, default: Sequence[str], description: str) -> list[str]:
    """Declare a string-array parameter (an empty default needs the explicit type)."""
    desc = ParameterDescriptor(description=description, type=ParameterType.PARAMETER_STRING_ARRAY)
    # An empty list would be declared as a byte array; declare the type explicitly then.
    initial = list(default) if default else Parameter.Type.STRING_ARRAY
    try:
        value = node.declare_parameter(name, initial, desc).value
    except ParameterUninitializedException:
        value = []
    return [str(v) for v in (value or [])]


def _checked_float(name: str, value: Any, lo: float, hi: float) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f"parameter '{name}' must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value) or not lo <= value <= hi:
        raise ParameterError(f"parameter '{name}' must be finite in [{lo}, {hi}], got {value!r}")
    return value


def use_sim_time_overrides() -> list[Parameter]:
    """All nodes run on sim time so that sample k carries time k*Ts (INTERFACE.md)."""
    return [Parameter("use_sim_time", Parameter.Type.BOOL, True)]


#: Executors an executable can spin on (the ``executor`` parameter of a node that offers it).
EXECUTORS = ("single", "events")


def declare_executor(node: Node, default: str = "single") -> str:
    """Offer the ``executor`` parameter; :func:`run_node` spins the node on that executor.

    ``events`` is rclpy's EventsExecutor: far fewer microseconds per callback, so a
    lockstep loop across processes runs faster (docs/BENCHMARKS.md), but no message info
    (publication stamps) for subscribers, so only nodes that need none offer it.
    """
    kind = declare_str(node, "executor", default, "executor this node spins on", EXECUTORS)
    node.spin_executor = kind  # type: ignore[attr-defined]
    return kind


def make_executor(kind: str, context: rclpy.Context | None = None) -> Executor:
    """A SingleThreadedExecutor (``single``) or an EventsExecutor (``events``)."""
    if kind == "events":
        from rclpy.experimental import EventsExecutor

        return EventsExecutor(context=context)
    if kind == "single":
        return SingleThreadedExecutor(context=context)
    raise ValueError(f"executor must be one of {list(EXECUTORS)}, got {kind!r}")


def spin(executor: Executor, context: rclpy.Context | None = None) -> None:
    """Spin until the context shuts down (Ctrl-C, SIGTERM, launch shutdown).

    A loop of ``spin_once`` rather than ``spin()``: in these rclpy wheels
    ``EventsExecutor.spin()`` busy-waits at full CPU, dispatches no callback and ignores
    SIGINT (measured), while its ``spin_once`` works; the loop serves both executors.
    """
    ok = (context or rclpy.get_default_context()).ok
    try:
        while ok():
            executor.spin_once(timeout_sec=0.1)
    except ExternalShutdownException:  # the EventsExecutor's way to say the context ended
        pass


def run_node(
    factory: Callable[..., Node],
    args: list[str] | None = None,
    *,
    finalize: Callable[[Node], None] | None = None,
) -> int:
    """Start an executable's node, spin it, end quietly; returns the process exit code.

    ``finalize`` runs once after spinning ends (Ctrl-C, SIGTERM, launch shutdown), before
    the node is destroyed: the recorder closes its bag there so nothing is lost.
    """
    try:
        context = rclpy.init(args=args)
    except RCLError as exc:
        # A malformed --params-file or bad --ros-args: say so, without a traceback.
        print(f"error: could not start ROS: {exc}", file=sys.stderr)
        return 2
    try:
        with context:
            try:
                node = factory()
            except (ParameterError, ParameterException) as exc:
                print(f"error: bad parameter: {exc}", file=sys.stderr)
                return 2
            executor = make_executor(getattr(node, "spin_executor", "single"))
            executor.add_node(node)
            try:
                spin(executor)  # returns when the context shuts down
            except KeyboardInterrupt:
                pass
            except RCLError:
                # A signal can shut the context down while the executor builds its wait
                # set; that is a normal stop, anything else is a real error.
                if rclpy.ok():
                    raise
            finally:
                if finalize is not None:
                    finalize(node)
                executor.remove_node(node)
                node.destroy_node()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    return 0


def declare_dataclass(node: Node, cls: type, prefix: str = "") -> Any:
    """Declare one ROS parameter per field of a config dataclass; build and validate it.

    Scalars keep their type; a tuple of pairs (e.g. load steps) travels as a flat double
    array ``[t1, v1, t2, v2, ...]``. The dataclass's own validation has the last word, and
    its message reaches the user as a :class:`ParameterError`.
    """
    values: dict[str, Any] = {}
    defaults = cls()
    for f in dataclasses.fields(cls):
        if f.name.startswith("_"):
            continue
        default = getattr(defaults, f.name)
        name = prefix + f.name
        if isinstance(default, tuple):
            desc = ParameterDescriptor(description=f"{f.name} as a flat list of pairs",
                                       type=ParameterType.PARAMETER_DOUBLE_ARRAY)
            flat = [float(x) for pair in default for x in pair]
            raw = node.declare_parameter(name, flat, desc).value or []
            if len(raw) % 2:
                raise ParameterError(f"parameter '{name}' needs pairs, got {len(raw)} numbers")
            values[f.name] = tuple(
                (float(raw[i]), float(raw[i + 1])) for i in range(0, len(raw), 2))
            continue
        ptype = (ParameterType.PARAMETER_BOOL if isinstance(default, bool)
                 else ParameterType.PARAMETER_INTEGER if isinstance(default, int)
                 else ParameterType.PARAMETER_DOUBLE)
        desc = ParameterDescriptor(description=f"{cls.__name__}.{f.name}", type=ptype)
        values[f.name] = node.declare_parameter(name, default, desc).value
    try:
        return cls.from_mapping(values) if hasattr(cls, "from_mapping") else cls(**values)
    except (TypeError, ValueError) as exc:
        raise ParameterError(str(exc)) from exc


class CommandGuard:
    """Rejects NaN, inf and out-of-range inputs: counted, warned (throttled), never used."""

    def __init__(self, node: Node, what: str, lo: float, hi: float) -> None:
        self._node, self.what, self.lo, self.hi = node, what, lo, hi
        self.rejected = 0

    def accept(self, value: float) -> bool:
        """True if ``value`` may be used; else count it and warn at most every 2 s."""
        if math.isfinite(value) and self.lo <= value <= self.hi:
            return True
        self.rejected += 1
        self._node.get_logger().warning(
            f"rejected {self.what} {value!r} (allowed [{self.lo}, {self.hi}]); holding the last "
            f"valid value ({self.rejected} rejected so far)", throttle_duration_sec=2.0)
        return False


class SampleGate:
    """Calls ``on_sample`` once per engine sample, when every watched topic has a new value.

    Lockstep drivers act on sample k only after all of its messages arrived; which topic
    the executor serves first does not matter, so the loop is deterministic across
    processes too. ``on_sample(values, valid)`` gets ``valid=False`` when any value is NaN
    or inf (rejected and counted by :attr:`guard`): the driver then holds its last
    command, but still answers, so a lockstep loop never stalls on a bad message.
    """

    def __init__(
        self,
        node: Node,
        topics: Sequence[str],
        on_sample: Callable[[dict[str, float], bool], None],
        qos: QoSProfile = SAMPLE_QOS,
    ) -> None:
        from std_msgs.msg import Float64

        self._latest: dict[str, float] = {}
        self._fresh: set[str] = set()
        self._topics = tuple(topics)
        self._on_sample = on_sample
        self.guard = CommandGuard(node, "input", -math.inf, math.inf)
        self._started_at = time.monotonic()  # wall time of the sample in progress
        self.samples = 0
        for topic in self._topics:
            node.create_subscription(
                Float64, topic, lambda msg, t=topic: self._on_message(t, msg.data), qos
            )

    def _on_message(self, topic: str, value: float) -> None:
        self._latest[topic] = value  # a repeat before completion keeps the newest
        if not self._fresh:
            self._started_at = time.monotonic()
        self._fresh.add(topic)
        if len(self._fresh) == len(self._topics):
            self._fresh.clear()
            values = dict(self._latest)
            valid = all([self.guard.accept(v) for v in values.values()])
            self.samples += 1
            self._on_sample(values, valid)

    def stale_topics(self, max_age: float) -> list[str]:
        """Topics still missing from a sample begun more than ``max_age`` wall s ago.

        Only a sample that has begun (some of its messages arrived) can be stale: when
        nothing arrives at all the loop is waiting on someone else, and a lockstep driver
        that answered anyway would push the engine ahead of its other drivers.
        """
        if not self._fresh or time.monotonic() - self._started_at <= max_age:
            return []
        return [t for t in self._topics if t not in self._fresh]

    def abandon(self) -> None:
        """Give up the sample in progress (its late topics were stale)."""
        self._fresh.clear()


def node_kwargs(kwargs: dict[str, Any]) -> dict[str, Any]:
    """Node keyword arguments with ``use_sim_time`` added to any ``parameter_overrides``.

    Node classes take ``**kwargs`` for Node (``context=``, ``parameter_overrides=``...)
    so tests and the in-process commands build them on an isolated context with their
    own parameters; sim time is forced on (INTERFACE.md: every node runs on sim time).
    """
    out = dict(kwargs)
    overrides = [p for p in out.pop("parameter_overrides", []) if p.name != "use_sim_time"]
    out["parameter_overrides"] = overrides + use_sim_time_overrides()
    return out


def overrides(**values: Any) -> list[Parameter]:
    """``overrides(mode="lockstep", max_samples=10)`` -> a Parameter list for a node."""
    return [Parameter(name, value=value) for name, value in values.items()]


def declare_float_list(node: Node, name: str, default: Sequence[float],
                       description: str) -> list[float]:
    """Declare a double-array parameter; every element must be finite."""
    desc = ParameterDescriptor(description=description, type=ParameterType.PARAMETER_DOUBLE_ARRAY)
    value = [float(v) for v in (node.declare_parameter(name, list(default), desc).value or [])]
    if not all(math.isfinite(v) for v in value):
        raise ParameterError(f"parameter '{name}' must hold finite numbers, got {value}")
    return value
