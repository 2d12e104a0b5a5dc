"""The launch files' Python side: argument strings -> the parameters of each node.

CI has no ros2 launch, so these tests hold what the launch files compute: defaults that
run with no argument (the shipped model, real time), clear errors for bad values, and
per-node parameters that every node really declares (a typo would be ignored by ROS).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from diesel_ros.nodes.parameters import overrides
from diesel_ros.system import launching
from diesel_ros.system.launching import (
    CLOSED_LOOP_ARGUMENTS,
    RECORD_ARGUMENTS,
    REPLAY_ARGUMENTS,
    LaunchArgumentError,
    closed_loop_spec,
    record_parameters,
    replay_parameters,
)
from diesel_ros.system.loop import loop_parameters, model_timing
from diesel_ros.system.session import LocalSession
from diesel_ros.system.share import default_model

BAGS = Path(__file__).resolve().parents[2] / "bags"


def _defaults(arguments: dict[str, tuple[str, str]], **values: str) -> dict[str, str]:
    return {**{name: default for name, (default, _) in arguments.items()}, **values}


NODE_CLASSES = {"engine": "EngineNode", "reference": "ReferenceNode",
                "controller": "ControllerNode", "baseline": "BaselineNode",
                "recorder": "Recorder", "excitation": "ExcitationNode", "player": "Player"}


def _node_class(name: str) -> type:
    import importlib

    return getattr(importlib.import_module(f"diesel_ros.nodes.{name}"), NODE_CLASSES[name])


def _assert_declared(params: dict[str, dict[str, object]], tmp_path: Path) -> None:
    """Build every node with its parameters; each name must be one it declares."""
    with LocalSession() as session:
        for name, values in params.items():
            if name == "recorder":
                values = {**values, "output": str(tmp_path / f"bag_{len(session.nodes)}")}
            node = session.add(_node_class(name), parameter_overrides=overrides(**values))
            undeclared = [key for key in values if not node.has_parameter(key)]
            assert not undeclared, f"{name} does not declare {undeclared}"


def test_every_argument_is_documented() -> None:
    for table in (CLOSED_LOOP_ARGUMENTS, RECORD_ARGUMENTS, REPLAY_ARGUMENTS):
        for name, (default, text) in table.items():
            assert isinstance(default, str) and len(text) > 20, name


def test_closed_loop_runs_with_no_argument_on_the_shipped_model() -> None:
    spec = closed_loop_spec(_defaults(CLOSED_LOOP_ARGUMENTS))
    assert spec.mode == "realtime" and spec.controller == "neural"
    assert spec.model == default_model() and (spec.model / "model.json").is_file()
    assert (spec.delay, spec.sample_time) == model_timing(default_model())
    params = loop_parameters(spec)
    assert params["reference"]["opacity_lead"] == spec.delay
    assert params["engine"]["mode"] == "realtime" and params["engine"]["max_samples"] == 0
    assert params["recorder"]["output"].startswith("rosbag2_")
    assert params["engine"]["wait_for_recorder"] is False  # real time keeps real time


def test_closed_loop_parameters_are_declared(tmp_path: Path) -> None:
    spec = closed_loop_spec(_defaults(CLOSED_LOOP_ARGUMENTS, mode="lockstep",
                                      bag=str(tmp_path / "bag")))
    params = loop_parameters(spec)
    assert params["engine"]["wait_for_recorder"] and params["recorder"]["acknowledge"]
    _assert_declared(params, tmp_path)


def test_baseline_loop_needs_no_model(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(launching, "default_model", lambda: tmp_path / "none")
    spec = closed_loop_spec(_defaults(CLOSED_LOOP_ARGUMENTS, controller="baseline"))
    assert spec.model is None and spec.delay == 4
    with pytest.raises(LaunchArgumentError, match=r"no model\.json"):
        closed_loop_spec(_defaults(CLOSED_LOOP_ARGUMENTS))


@pytest.mark.parametrize(("name", "value", "match"), [
    ("controller", "pid", "unknown controller .pid.: the known ones are neural, baseline, nmpc"),
    ("mode", "fast", "mode must be one of"),
    ("eta_op", "nan", "eta_op must be a number"),
    ("eta_op", "-1", "eta_op must be a number"),
    ("learning", "yes", "learning must be true or false"),
])
def test_bad_closed_loop_arguments_are_clear_errors(name: str, value: str, match: str) -> None:
    with pytest.raises(LaunchArgumentError, match=match):
        closed_loop_spec(_defaults(CLOSED_LOOP_ARGUMENTS, **{name: value}))


def test_record_parameters_are_declared(tmp_path: Path) -> None:
    params = record_parameters(_defaults(RECORD_ARGUMENTS, bag=str(tmp_path / "b"),
                                         duration="30", noise="true", seed="3"))
    assert params["engine"]["max_samples"] == 301 and params["engine"]["noise_seed"] == 1003
    assert params["engine"]["wait_for_recorder"] and params["recorder"]["acknowledge"]
    _assert_declared(params, tmp_path)
    with pytest.raises(LaunchArgumentError, match="duration"):
        record_parameters(_defaults(RECORD_ARGUMENTS, duration="inf"))


def test_replay_parameters_are_declared(tmp_path: Path) -> None:
    params = replay_parameters(_defaults(REPLAY_ARGUMENTS, bag=str(BAGS / "validation"),
                                         out=str(tmp_path / "out")))
    assert "/engine/pump_position" not in params["player"]["topics"]
    assert params["controller"]["learning"] is False
    _assert_declared(params, tmp_path)
    with pytest.raises(LaunchArgumentError, match="bag:=DIR is required"):
        replay_parameters(_defaults(REPLAY_ARGUMENTS))


@pytest.mark.parametrize("name", ["closed_loop", "record", "replay"])
def test_launch_files_declare_the_shared_arguments(name: str) -> None:
    text = (Path(__file__).resolve().parents[2] / "launch" / f"{name}.launch.py").read_text()
    table = {"closed_loop": "CLOSED_LOOP", "record": "RECORD", "replay": "REPLAY"}[name]
    assert f"launch_description({table}_ARGUMENTS" in text


@pytest.mark.parametrize(("mode", "controller", "expected"), [
    ("realtime", "neural", {"controller": {"DIESEL_ROS_JIT": "0"}}),
    ("lockstep", "neural", {}),
    ("realtime", "baseline", {}),
])
def test_only_a_realtime_neural_controller_runs_its_numpy_reference(
        mode: str, controller: str, expected: dict[str, dict[str, str]]) -> None:
    params = launching.closed_loop_parameters(
        _defaults(CLOSED_LOOP_ARGUMENTS, mode=mode, controller=controller))
    assert launching.node_environment(params) == expected
