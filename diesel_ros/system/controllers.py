"""The controllers a loop can run, in one table: kind -> node, parameters, start, model.

Every place that starts a closed loop (``diesel-ros loop`` / ``sweep`` in one process,
``loop --processes``, ``closed_loop.launch.py``, ``compare``, the pytest plugin) asks this
registry what a controller kind means, instead of comparing strings of its own: which
node (and executable) drives the pump, which of the loop's settings become its ROS
parameters, which parameter starts it at rest, and whether it needs an identified model.
An unknown kind is one :class:`UnknownControllerError` naming the known ones, never a
silent fallback to another controller. :func:`controller_entry` is the one call a caller
needs: ``controller_entry("nmpc").node == "nmpc"``.

The node classes are imported only when :meth:`ControllerEntry.node_class` is called, so
reading the table (the launch files' argument parsing, ``compare``'s job planning) loads
neither rclpy nor CasADi.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path
from typing import TYPE_CHECKING, Protocol

if TYPE_CHECKING:
    from diesel_ros.nodes.driver import DriverNode

__all__ = [
    "CONTROLLERS",
    "ControllerEntry",
    "ControllerKind",
    "LoopSettings",
    "UnknownControllerError",
    "controller_entry",
    "controller_kind",
    "model_controllers",
]


class ControllerKind(StrEnum):
    """Who drives the pump position (``LoopSpec.controller``, ``--controller``, launch)."""

    NEURAL = "neural"  #: NN_U of eq. (23), learning online by eq. (21)
    BASELINE = "baseline"  #: PI governor under the smoke-limiter map
    NMPC = "nmpc"  #: nonlinear MPC on the identified model (CasADi: SQP or IPOPT)


class UnknownControllerError(ValueError):
    """A controller kind that is not in the registry."""


class LoopSettings(Protocol):
    """What of a loop description a controller's parameters are made from.

    :class:`diesel_ros.system.loop.LoopSpec` is one; the protocol keeps this table free
    of an import of the loop module (which imports the table).
    """

    model: Path | None
    sample_time: float
    eta_op: float
    learning: bool
    weights: Path | None
    save_weights: Path | None
    opacity_weight: float
    mode: str  #: the engine's mode (an EngineMode, itself a str)


def _path(value: Path | None) -> str:
    return str(value or "")  # a ROS string parameter: '' means none


def _neural_parameters(s: LoopSettings) -> dict[str, object]:
    return {"model": _path(s.model), "eta_op": float(s.eta_op), "learning": bool(s.learning),
            "sample_time": float(s.sample_time), "weights": _path(s.weights),
            "save_weights": _path(s.save_weights)}


def _nmpc_parameters(s: LoopSettings) -> dict[str, object]:
    # the engine's mode: in lockstep no wall-clock budget may change the NMPC's result
    return {"model": _path(s.model), "sample_time": float(s.sample_time),
            "opacity_weight": float(s.opacity_weight), "mode": str(s.mode)}


def _baseline_parameters(s: LoopSettings) -> dict[str, object]:
    return {"sample_time": float(s.sample_time)}


def _neural_node() -> type[DriverNode]:
    from diesel_ros.nodes.controller import ControllerNode

    return ControllerNode


def _nmpc_node() -> type[DriverNode]:
    from diesel_ros.nodes.nmpc import NmpcNode

    return NmpcNode


def _baseline_node() -> type[DriverNode]:
    from diesel_ros.nodes.baseline import BaselineNode

    return BaselineNode


@dataclass(frozen=True)
class ControllerEntry:
    """One controller kind: its node and what the loop hands it."""

    kind: ControllerKind
    node: str  #: node name and executable (``ros2 run diesel_ros NODE``)
    needs_model: bool  #: plans or learns through an identified model (``model``)
    at_rest_parameter: str  #: the parameter that takes the at-rest pump position
    knob: str  #: its trade-off parameter (what ``compare`` sweeps)
    description: str  #: one line, for ``--help`` and launch arguments
    _parameters: Callable[[LoopSettings], dict[str, object]]
    _node_class: Callable[[], type[DriverNode]]

    def parameters(self, settings: LoopSettings) -> dict[str, object]:
        """The node's ROS parameters that the loop ``settings`` decide."""
        return self._parameters(settings)

    def node_class(self) -> type[DriverNode]:
        """The rclpy node class (imported now: rclpy, and CasADi for the NMPC)."""
        return self._node_class()


#: The registry: every controller a loop can run.
CONTROLLERS: Mapping[ControllerKind, ControllerEntry] = {
    e.kind: e for e in (
        ControllerEntry(ControllerKind.NEURAL, "controller", True, "network.init_command",
                        "eta_op", "NN_U, learning online by eq. (21)",
                        _neural_parameters, _neural_node),
        ControllerEntry(ControllerKind.BASELINE, "baseline", False, "initial_integral",
                        "lambda_min", "PI governor under the smoke-limiter map",
                        _baseline_parameters, _baseline_node),
        ControllerEntry(ControllerKind.NMPC, "nmpc", True, "init_command",
                        "opacity_weight", "nonlinear MPC on the model (CasADi)",
                        _nmpc_parameters, _nmpc_node),
    )
}


def controller_kind(name: str | ControllerKind) -> ControllerKind:
    """``name`` as a :class:`ControllerKind`; :class:`UnknownControllerError` if unknown."""
    try:
        return ControllerKind(name)
    except ValueError:
        known = ", ".join(k.value for k in ControllerKind)
        raise UnknownControllerError(
            f"unknown controller {name!r}: the known ones are {known}") from None


def controller_entry(name: str | ControllerKind) -> ControllerEntry:
    """The registry entry of controller ``name`` (the one function callers need)."""
    return CONTROLLERS[controller_kind(name)]


def model_controllers() -> tuple[ControllerKind, ...]:
    """The kinds that need an identified model."""
    return tuple(k for k, e in CONTROLLERS.items() if e.needs_model)
