"""ROS's parameter rules, node by node: every declared parameter is live or refused.

Each node of the package is built, and every parameter it declares is listed, described
and set through its parameter services with rclpy's ``AsyncParameterClient``, which is
what ``ros2 param list / describe / set`` call (the ros2cli itself is not installed
here). A start-only parameter must be refused by rclpy with its standard read-only
reason and keep its value; a live one must be accepted and change what the node does
(checked per parameter below). A parameter in neither list fails the test, so a new one
has to be classified.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from rcl_interfaces.msg import ParameterType
from rclpy.exceptions import ParameterUninitializedException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient

from diesel_ros import topics
from diesel_ros.nodes.parameters import overrides

BAGS = Path(__file__).resolve().parents[2] / "bags"

SAMPLE = {topics.SPEED: 1100.0, topics.INTAKE_PRESSURE: 115.0, topics.AIRFLOW: 0.08,
          topics.OPACITY: 3.0, topics.REFERENCE_SPEED: 1400.0, topics.REFERENCE_OPACITY: 1.0}


def _nodes(tmp_path: Path, model: Path) -> dict[str, tuple[type[Node], dict[str, Any]]]:
    """Node id -> (class, start parameters): every executable, each option set walked."""
    from diesel_ros.nodes.baseline import BaselineNode
    from diesel_ros.nodes.controller import ControllerNode
    from diesel_ros.nodes.echo import Echo
    from diesel_ros.nodes.engine import EngineNode
    from diesel_ros.nodes.excitation import ExcitationNode
    from diesel_ros.nodes.nmpc import NmpcNode
    from diesel_ros.nodes.player import Player
    from diesel_ros.nodes.recorder import Recorder
    from diesel_ros.nodes.reference import ReferenceNode

    return {
        "engine_lockstep": (EngineNode, {"mode": "lockstep"}),
        "engine_realtime": (EngineNode, {"mode": "realtime"}),
        "excitation_aprbs": (ExcitationNode, {"signal": "aprbs"}),
        "excitation_steps": (ExcitationNode, {"signal": "steps"}),
        "excitation_chirp": (ExcitationNode, {"signal": "chirp"}),
        "reference": (ReferenceNode, {}),
        "controller": (ControllerNode, {"model": str(model)}),
        "baseline": (BaselineNode, {}),
        "nmpc": (NmpcNode, {}),  # the shipped model
        "recorder": (Recorder, {"output": str(tmp_path / "bag")}),
        "player": (Player, {"bag": str(BAGS / "validation"), "exit_on_end": False}),
        "echo": (Echo, {}),
    }


NODE_IDS = ["engine_lockstep", "engine_realtime", "excitation_aprbs", "excitation_steps",
            "excitation_chirp", "reference", "controller", "baseline", "nmpc", "recorder",
            "player", "echo"]


# -- what a live set must change ---------------------------------------------------------
def _sim_time(node: Node) -> tuple[Parameter[Any], Callable[[], bool]]:
    # rclpy's own (our nodes run on sim time, the benchmarks' echo does not): a set
    # switches the node's clock between sim time and wall time
    now = node.get_clock().ros_time_is_active
    return (Parameter("use_sim_time", value=not now),
            lambda: node.get_clock().ros_time_is_active is not now)


def _eta_op(node: Any) -> tuple[Parameter[Any], Callable[[], bool]]:
    assert node.controller.eta_op == 0.2

    def changed() -> bool:
        # what eq. (21) weights the opacity error with, and what a save would write
        return (node.controller.eta_op == 0.9
                and node.controller.snapshot_config().eta_op == 0.9)

    return Parameter("eta_op", value=0.9), changed


def _learning(node: Any) -> tuple[Parameter[Any], Callable[[], bool]]:
    node.compute(SAMPLE)
    node.compute(SAMPLE)
    before = node.controller.weights

    def frozen() -> bool:
        for _ in range(3):
            node.compute(SAMPLE)
        return (node.controller.weights == before).all() and not node.controller.learning

    return Parameter("learning", value=False), frozen


def _opacity_weight(node: Any) -> tuple[Parameter[Any], Callable[[], bool]]:
    assert node.controller.opacity_weight == 10.0
    return (Parameter("opacity_weight", value=30.0),
            lambda: node.controller.opacity_weight == 30.0
            and node.controller.config.opacity_weight == 10.0)  # start config kept, live value


LIVE: dict[str, Callable[[Any], tuple[Parameter[Any], Callable[[], bool]]]] = {
    "use_sim_time": _sim_time}
LIVE_BY_NODE = {"controller": {"eta_op": _eta_op, "learning": _learning},
                "nmpc": {"opacity_weight": _opacity_weight}}


def _another_value(value: Any, ptype: int) -> Any:
    """A value of the same type (read-only refusal comes before any range check)."""
    if ptype == ParameterType.PARAMETER_BOOL:
        return not value
    if ptype == ParameterType.PARAMETER_INTEGER:
        return int(value) + 1
    if ptype == ParameterType.PARAMETER_DOUBLE:
        return float(value) + 0.5
    if ptype == ParameterType.PARAMETER_STRING:
        return str(value) + "x"
    if ptype == ParameterType.PARAMETER_STRING_ARRAY:
        return [*list(value or []), "/x"]
    if ptype == ParameterType.PARAMETER_DOUBLE_ARRAY:
        return [*list(value or []), 1.0, 2.0]
    raise AssertionError(f"no test value for parameter type {ptype}")


def _value(node: Node, name: str) -> Any:
    try:
        return node.get_parameter(name).value
    except ParameterUninitializedException:  # declared with a type and no value (unset)
        return None


class _Client:
    """``ros2 param`` in a test: rclpy's parameter client, spun on the test's executor."""

    def __init__(self, context: Any, executor: Any, spin: Any, target: Node) -> None:
        self.node = Node("param_cli", context=context)
        executor.add_node(self.node)
        self._executor, self._spin = executor, spin
        self.client = AsyncParameterClient(self.node, target.get_name())
        assert spin(executor, self.client.services_are_ready, timeout=10)

    def call(self, future: Any) -> Any:
        assert self._spin(self._executor, future.done, timeout=10)
        return future.result()

    def names(self) -> list[str]:
        return list(self.call(self.client.list_parameters()).result.names)

    def describe(self, names: list[str]) -> dict[str, Any]:
        return {d.name: d for d in self.call(self.client.describe_parameters(names)).descriptors}

    def set(self, *params: Parameter[Any]) -> Any:
        return self.call(self.client.set_parameters(list(params))).results

    def set_atomically(self, *params: Parameter[Any]) -> Any:
        return self.call(self.client.set_parameters_atomically(list(params))).result


@pytest.mark.parametrize("node_id", NODE_IDS)
def test_every_parameter_is_live_or_refused(node_id: str, ros_context, executor, spin,
                                            tmp_path: Path, engine_model_dir) -> None:
    cls, start = _nodes(tmp_path, Path(engine_model_dir))[node_id]
    node = cls(context=ros_context, parameter_overrides=overrides(**start))
    executor.add_node(node)
    cli = _Client(ros_context, executor, spin, node)
    names = cli.names()
    assert names and "use_sim_time" in names
    described = cli.describe(names)
    live = {**LIVE, **LIVE_BY_NODE.get(node.get_name(), {})}
    assert {n for n, d in described.items() if not d.read_only} == set(live), \
        "a parameter is neither read-only nor a checked live one"
    for name in names:
        if name in live:
            continue
        before = _value(node, name)
        (result,) = cli.set(Parameter(name, value=_another_value(before,
                                                                 described[name].type)))
        assert not result.successful, f"{node_id}: start-only '{name}' was set live"
        assert result.reason == f"Trying to set a read-only parameter: {name}.", result.reason
        assert _value(node, name) == before
    for name, check in live.items():
        param, changed = check(node)
        (result,) = cli.set(param)
        assert result.successful, f"{node_id}: live '{name}' refused: {result.reason}"
        assert node.get_parameter(name).value == param.value
        assert changed(), f"{node_id}: setting '{name}' changed nothing"


def test_a_refused_batch_changes_nothing(ros_context, executor, spin, engine_model_dir) -> None:
    """[eta_op, model] in one atomic set: refused as a whole; eta_op not applied either."""
    from diesel_ros.nodes.controller import ControllerNode

    node = ControllerNode(context=ros_context,
                          parameter_overrides=overrides(model=str(engine_model_dir)))
    executor.add_node(node)
    cli = _Client(ros_context, executor, spin, node)
    result = cli.set_atomically(Parameter("eta_op", value=0.7),
                                Parameter("model", value="/elsewhere"))
    assert not result.successful and "read-only" in result.reason
    assert node.controller.eta_op == 0.2 and node.get_parameter("eta_op").value == 0.2


@pytest.mark.parametrize(("name", "value", "reason"), [
    ("eta_op", -1.0, "range"),  # ROS's own range check
    ("eta_op", float("nan"), ""),
    ("learning", "yes", "type"),  # ROS's own type check
])
def test_a_bad_live_value_is_refused_and_not_applied(ros_context, executor, spin,
                                                     engine_model_dir, name: str,
                                                     value: Any, reason: str) -> None:
    from diesel_ros.nodes.controller import ControllerNode

    node = ControllerNode(context=ros_context,
                          parameter_overrides=overrides(model=str(engine_model_dir)))
    executor.add_node(node)
    cli = _Client(ros_context, executor, spin, node)
    (result,) = cli.set(Parameter(name, value=value))
    assert not result.successful and reason in result.reason.lower()
    assert node.controller.eta_op == 0.2 and node.controller.learning is True
    assert node.get_parameter("eta_op").value == 0.2


def test_option_enums_are_the_words_the_core_accepts(tmp_path: Path) -> None:
    """The nodes' option sets and the core's own checks agree, word for word."""
    from diesel_ros.bag import BagError, BagWriter
    from diesel_ros.control import ControlError, ControllerConfig
    from diesel_ros.nodes.options import Compression, ExcitationSignal, OpacityPenalty
    from diesel_ros.signals.excitation import KINDS

    for penalty in OpacityPenalty:
        assert ControllerConfig(opacity_penalty=penalty.value).opacity_penalty == penalty
    with pytest.raises(ControlError):
        ControllerConfig(opacity_penalty="one_sided")
    for i, compression in enumerate(Compression):
        BagWriter(tmp_path / f"bag{i}", compression=compression.value).close()
    with pytest.raises(BagError, match="compression"):
        BagWriter(tmp_path / "bad", compression="gzip")
    assert sorted(ExcitationSignal) == sorted(KINDS)
