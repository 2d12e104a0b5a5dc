"""Declaring node parameters: ranged, typed, validated, with descriptors.

A node's parameters are its user interface (``ros2 param``, YAML files, launch), so every
one is declared with a descriptor that says what it means and, for numbers, the range ROS
itself enforces; the checks here add what ROS does not (finite values, choices, pairs).
A value a node cannot run with raises :class:`ParameterError`, which the executables turn
into one ``error: bad parameter: ...`` line and exit code 2.

ROS's own rules for changes while a node runs (``ros2 param set``): a parameter is read at
start only unless it is declared ``live=True``; the others carry ``read_only`` in their
descriptor, so rclpy itself refuses a set with its standard reason ("Trying to set a
read-only parameter"), atomically for a whole batch. A live parameter is checked by its
node's on-set callback, which only validates, and applied by the post-set callback, once
the set has succeeded (:func:`serve_live_parameters`): the running value and the ROS
parameter never disagree.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path
from typing import Any, TypeVar

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
    SetParametersResult,
)
from rclpy.exceptions import ParameterUninitializedException
from rclpy.node import Node
from rclpy.parameter import Parameter

__all__ = [
    "LiveParameter",
    "ParameterError",
    "check_number",
    "check_params_files",
    "check_undeclared",
    "declare_bool",
    "declare_choice",
    "declare_dataclass",
    "declare_float",
    "declare_float_list",
    "declare_int",
    "declare_model",
    "declare_str",
    "declare_str_list",
    "node_kwargs",
    "overrides",
    "serve_live_parameters",
    "use_sim_time_overrides",
]


class ParameterError(ValueError):
    """A node parameter has a value the node cannot run with."""


def declare_float(
    node: Node, name: str, default: float, lo: float, hi: float, description: str,
    *, live: bool = False,
) -> float:
    """Declare a ranged double parameter; ROS itself rejects values outside [lo, hi]."""
    desc = ParameterDescriptor(
        description=description,
        type=ParameterType.PARAMETER_DOUBLE,
        floating_point_range=[FloatingPointRange(from_value=lo, to_value=hi, step=0.0)],
        read_only=not live,
    )
    value: Any = node.declare_parameter(name, float(default), desc).value
    return _checked_float(name, value, lo, hi)


def declare_int(
    node: Node, name: str, default: int, lo: int, hi: int, description: str,
    *, live: bool = False,
) -> int:
    """Declare a ranged integer parameter."""
    desc = ParameterDescriptor(
        description=description,
        type=ParameterType.PARAMETER_INTEGER,
        integer_range=[IntegerRange(from_value=lo, to_value=hi, step=1)],
        read_only=not live,
    )
    value: Any = node.declare_parameter(name, int(default), desc).value
    if not isinstance(value, int) or not lo <= value <= hi:
        raise ParameterError(
            f"parameter '{name}' must be an integer in [{lo}, {hi}], got {value!r}")
    return value


def declare_str(
    node: Node, name: str, default: str, description: str, choices: Sequence[str] | None = None
) -> str:
    """Declare a string parameter (read at start only), optionally restricted to ``choices``."""
    text = description + (f" (one of: {', '.join(choices)})" if choices else "")
    desc = ParameterDescriptor(description=text, type=ParameterType.PARAMETER_STRING,
                               read_only=True)
    value: Any = node.declare_parameter(name, default, desc).value
    if not isinstance(value, str):
        raise ParameterError(f"parameter '{name}' must be a string, got {value!r}")
    if choices is not None and value not in choices:
        raise ParameterError(f"parameter '{name}' must be one of {list(choices)}, got {value!r}")
    return value


E = TypeVar("E", bound=StrEnum)


def declare_choice(node: Node, name: str, default: E, description: str) -> E:
    """Declare a string parameter whose values are the members of ``default``'s enum.

    The descriptor lists the allowed words; anything else is a :class:`ParameterError`
    naming them. Returns the member, so callers compare enums, never loose strings.
    """
    cls = type(default)
    return cls(declare_str(node, name, default.value, description, [m.value for m in cls]))


def declare_bool(node: Node, name: str, default: bool, description: str,
                 *, live: bool = False) -> bool:
    """Declare a boolean parameter."""
    desc = ParameterDescriptor(description=description, type=ParameterType.PARAMETER_BOOL,
                               read_only=not live)
    value: Any = node.declare_parameter(name, bool(default), desc).value
    if not isinstance(value, bool):
        raise ParameterError(f"parameter '{name}' must be a boolean, got {value!r}")
    return value


def declare_model(node: Node) -> Path:
    """Declare ``model`` (read-only): the identified model, by default the shipped one.

    ``ros2 run diesel_ros controller`` with no parameter then runs as under the launch
    file, through ``share/diesel_ros/models/default``; the log says which model is used.
    """
    text = declare_str(node, "model", "", "identified model directory ('': the model "
                                          "shipped in the package)")
    if text:
        return Path(text)
    from diesel_ros.share import default_model

    try:
        model = default_model()
    except FileNotFoundError as exc:
        raise ParameterError(f"no model:= given, and no shipped model: {exc}") from exc
    node.get_logger().info(f"no model:= given: using the model shipped in the package, {model}")
    return model


def declare_str_list(node: Node, name: str, default: Sequence[str], description: str) -> list[str]:
    """Declare a string-array parameter (an empty default needs the explicit type)."""
    desc = ParameterDescriptor(description=description, type=ParameterType.PARAMETER_STRING_ARRAY,
                               read_only=True)
    # An empty list would be declared as a byte array; declare the type explicitly then.
    initial = list(default) if default else Parameter.Type.STRING_ARRAY
    try:
        value: Any = node.declare_parameter(name, initial, desc).value
    except ParameterUninitializedException:
        value = []
    return [str(v) for v in (value or [])]


def declare_float_list(node: Node, name: str, default: Sequence[float],
                       description: str) -> list[float]:
    """Declare a double-array parameter; every element must be finite."""
    desc = ParameterDescriptor(description=description, type=ParameterType.PARAMETER_DOUBLE_ARRAY,
                               read_only=True)
    value = [float(v) for v in (node.declare_parameter(name, list(default), desc).value or [])]
    if not all(math.isfinite(v) for v in value):
        raise ParameterError(f"parameter '{name}' must hold finite numbers, got {value}")
    return value


def _checked_float(name: str, value: Any, lo: float, hi: float) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f"parameter '{name}' must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value) or not lo <= value <= hi:
        raise ParameterError(f"parameter '{name}' must be finite in [{lo}, {hi}], got {value!r}")
    return value


def declare_dataclass(node: Node, cls: type, prefix: str = "") -> Any:
    """Declare one ROS parameter per field of a config dataclass; build and validate it.

    Every field is read at start only. Scalars keep their type; a tuple of pairs (e.g. load
    steps) travels as a flat double array ``[t1, v1, t2, v2, ...]``. The dataclass's own
    validation has the last word, and its message reaches the user as a
    :class:`ParameterError`.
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
                                       type=ParameterType.PARAMETER_DOUBLE_ARRAY,
                                       read_only=True)
            flat = [float(x) for pair in default for x in pair]
            # An empty default would be declared as a byte array, refusing every value
            # (load_steps); declare the type itself then, as declare_str_list does.
            initial: Any = flat if flat else Parameter.Type.DOUBLE_ARRAY
            try:
                raw: Any = node.declare_parameter(name, initial, desc).value or []
            except ParameterUninitializedException:
                raw = []
            if len(raw) % 2:
                raise ParameterError(f"parameter '{name}' needs pairs, got {len(raw)} numbers")
            values[f.name] = tuple(
                (float(raw[i]), float(raw[i + 1])) for i in range(0, len(raw), 2))
            continue
        ptype = (ParameterType.PARAMETER_BOOL if isinstance(default, bool)
                 else ParameterType.PARAMETER_INTEGER if isinstance(default, int)
                 else ParameterType.PARAMETER_DOUBLE)
        desc = ParameterDescriptor(description=f"{cls.__name__}.{f.name}", type=ptype,
                                   read_only=True)
        values[f.name] = node.declare_parameter(name, default, desc).value
    try:
        return cls.from_mapping(values) if hasattr(cls, "from_mapping") else cls(**values)
    except (TypeError, ValueError) as exc:
        raise ParameterError(str(exc)) from exc


@dataclass(frozen=True)
class LiveParameter:
    """A parameter that may change while the node runs: how to check it, how to apply it.

    ``check(value)`` returns the value to apply or raises ``ValueError``/``TypeError`` (or
    an error family of the core, itself a ``ValueError``) with the reason the set is
    refused; ``apply(checked)`` changes the running node and must not fail.
    """

    check: Callable[[Any], Any]
    apply: Callable[[Any], None]


def check_number(validate: Callable[[float], object]) -> Callable[[Any], float]:
    """A :attr:`LiveParameter.check` for a number that ``validate`` accepts or refuses.

    ``validate(value)`` raises ``ValueError`` (the core's config errors are ones) for a
    value the node cannot use, and changes nothing: a config built to check it, say.
    """
    def check(value: Any) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise TypeError(f"must be a number, got {value!r}")
        validate(float(value))
        return float(value)

    return check


def serve_live_parameters(node: Node, live: Mapping[str, LiveParameter]) -> None:
    """Validate live sets in the on-set callback, apply them in the post-set callback.

    rclpy has refused read-only names and out-of-range values before the on-set callback
    runs; the callback checks the live ones and refuses the whole batch with the first
    reason, changing nothing; only once the set succeeded does the post-set callback
    apply each value. The names must have been declared ``live=True``.
    """
    for name in live:
        if node.describe_parameter(name).read_only:
            raise ValueError(f"parameter '{name}' is read-only: declare it live=True")

    def validate(params: list[Parameter[Any]]) -> SetParametersResult:
        for p in params:
            if p.name in live:
                try:
                    live[p.name].check(p.value)
                except (TypeError, ValueError) as exc:
                    return SetParametersResult(successful=False,
                                               reason=f"{p.name}: {exc}")
        return SetParametersResult(successful=True)

    def apply(params: list[Parameter[Any]]) -> None:
        for p in params:
            if p.name in live:
                entry = live[p.name]
                entry.apply(entry.check(p.value))

    node.add_on_set_parameters_callback(validate)
    node.add_post_set_parameters_callback(apply)


def use_sim_time_overrides() -> list[Parameter[Any]]:
    """All nodes run on sim time so that sample k carries time k*Ts (INTERFACE.md)."""
    return [Parameter("use_sim_time", Parameter.Type.BOOL, True)]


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


def overrides(**values: Any) -> list[Parameter[Any]]:
    """``overrides(mode="lockstep", max_samples=10)`` -> a Parameter list for a node."""
    return [Parameter(name, value=value) for name, value in values.items()]


def check_undeclared(node: Node) -> None:
    """Refuse overrides of parameters the node never declared (a typo'd name).

    rclpy keeps an override of an undeclared name (``-p modee:=realtime``, a ``load_cc:``
    key of a params file) silently and the node runs on the default: call this after
    the node declared everything, so the user learns of the typo instead.
    """
    declared = set(node._parameters)
    unknown = sorted(set(node._parameter_overrides) - declared)
    if unknown:
        close = {n: _closest(n, declared) for n in unknown}
        hints = ", ".join(f"'{n}'" + (f" (did you mean '{c}'?)" if c else "")
                          for n, c in close.items())
        raise ParameterError(f"node '{node.get_name()}' has no parameter {hints}")


def _closest(name: str, declared: set[str]) -> str | None:
    import difflib

    found = difflib.get_close_matches(name, sorted(declared), n=1, cutoff=0.75)
    return found[0] if found else None


def params_files(argv: Sequence[str]) -> list[str]:
    """The ``--params-file`` paths of the ``--ros-args`` sections of ``argv``."""
    files, in_ros, it = [], False, iter(argv)
    for arg in it:
        if arg == "--ros-args":
            in_ros = True
        elif arg == "--":
            in_ros = False
        elif in_ros and arg == "--params-file":
            files.append(next(it, ""))
    return files


#: Names of the nodes of this package: a params file section named after one of them is
#: meant for that node, so a file shared by several nodes passes.
NODE_NAMES = ("engine", "excitation", "reference", "controller", "baseline", "nmpc",
              "recorder", "player")


def check_params_files(node: Node, argv: Sequence[str]) -> None:
    """Refuse a params file section that looks misspelt (``engin:``, ``contoler:``).

    rcl applies a section to the nodes its key matches and ignores the rest, so a
    misspelt section leaves its parameters unapplied, without a word. A section applies
    when its key's last component is the node's name or a wildcard (``/**``); a key that
    names another node of this package, or a node unlike any of them (your own), is
    another node's business; a key close to a name here but not equal is refused.
    """
    import yaml

    name = node.get_name()
    names = sorted({name, *NODE_NAMES})
    for path in params_files(argv):
        try:
            data = yaml.safe_load(Path(path).read_text(encoding="utf-8"))
        except (OSError, yaml.YAMLError):
            continue  # rcl itself reported an unreadable or malformed file already
        except UnicodeDecodeError:
            continue  # rcl read it as UTF-16 (a \xff\xfe BOM): it has no section to check
        if not isinstance(data, dict):
            continue
        for key in data:
            last = ([part for part in str(key).split("/") if part][-1:] or ["**"])[0]
            if last in (*names, "*", "**"):
                continue
            close = _closest(last, set(names))
            if close:
                raise ParameterError(
                    f"params file {path}: section '{key}' matches no node (did you mean "
                    f"'{close}'? this node is '{name}')")
