"""Unknown parameters end the node: a typo'd key, a misspelt section, an undeclared -p."""

from __future__ import annotations

from pathlib import Path

import pytest

from diesel_ros.nodes.baseline import BaselineNode
from diesel_ros.nodes.engine import EngineNode
from diesel_ros.nodes.parameters import params_files
from diesel_ros.nodes.runtime import run_node

CONFIG = Path(__file__).resolve().parents[2] / "config"


def _fails(factory, argv, capsys, *needles: str) -> None:
    assert run_node(factory, argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: bad parameter: "), err
    for needle in needles:
        assert needle in err[0]


def test_undeclared_ros_arg_is_refused(capsys) -> None:
    _fails(EngineNode, ["engine", "--ros-args", "-p", "modee:=realtime"], capsys,
           "'modee'", "did you mean 'mode'")


def test_typo_key_in_params_file_is_refused(tmp_path: Path, capsys) -> None:
    path = tmp_path / "engine.yaml"
    path.write_text("engine:\n  ros__parameters:\n    load_cc: 0.02\n")
    _fails(EngineNode, ["engine", "--ros-args", "--params-file", str(path)], capsys,
           "'load_cc'", "'load_c'")


@pytest.mark.parametrize(("section", "meant"), [
    ("engin", "engine"), ("/engin", "engine"), ("/ns/contoller", "controller"),
    ("engine_", "engine")])
def test_misspelt_section_is_refused(tmp_path: Path, capsys, section: str,
                                     meant: str) -> None:
    path = tmp_path / "engine.yaml"
    path.write_text(f"{section}:\n  ros__parameters:\n    mode: realtime\n")
    _fails(EngineNode, ["engine", "--ros-args", "--params-file", str(path)], capsys,
           f"section '{section}'", "matches no node", f"did you mean '{meant}'")


def test_a_file_shared_with_other_nodes_passes(tmp_path: Path, ros_context) -> None:
    from diesel_ros.nodes.parameters import check_params_files

    path = tmp_path / "all.yaml"
    path.write_text("engine:\n  ros__parameters:\n    mode: lockstep\n"
                    "baseline:\n  ros__parameters:\n    kp: 0.001\n"
                    "my_logger:\n  ros__parameters:\n    rate: 2.0\n")
    node = EngineNode(context=ros_context)
    try:
        check_params_files(node, ["engine", "--ros-args", "--params-file", str(path)])
    finally:
        node.destroy_node()


def test_wildcard_section_with_an_unknown_key_is_refused(tmp_path: Path, capsys) -> None:
    path = tmp_path / "all.yaml"
    path.write_text("/**:\n  ros__parameters:\n    kp: 0.001\n    k_p: 0.002\n")
    _fails(BaselineNode, ["baseline", "--ros-args", "--params-file", str(path)], capsys,
           "'k_p'")


def test_params_files_are_found_in_ros_args_only() -> None:
    argv = ["x", "--params-file", "no", "--ros-args", "--params-file", "a.yaml", "-p",
            "k:=1", "--", "--params-file", "no2", "--ros-args", "--params-file", "b.yaml"]
    assert params_files(argv) == ["a.yaml", "b.yaml"]


def test_undeclared_controller_parameter_is_refused(capsys, engine_model_dir) -> None:
    from diesel_ros.nodes.controller import ControllerNode

    _fails(ControllerNode, ["controller", "--ros-args", "-p", f"model:={engine_model_dir}",
                            "-p", "eta_opp:=0.9"], capsys, "'eta_opp'", "'eta_op'")


def _factory(stem: str) -> object:
    """The Node class of ``diesel_ros.nodes.<stem>`` (the node a config file is for)."""
    import importlib
    import inspect

    from rclpy.node import Node

    module = importlib.import_module(f"diesel_ros.nodes.{stem}")
    found = [c for _, c in inspect.getmembers(module, inspect.isclass)
             if issubclass(c, Node) and c is not Node and c.__module__ == module.__name__]
    assert len(found) == 1, (stem, found)
    return found[0]


def _required(stem: str, tmp_path: Path, model_dir: object) -> dict[str, str]:
    """Parameters a node cannot start without (its config file leaves them empty)."""
    bag = Path(__file__).resolve().parents[2] / "bags" / "validation"
    return {"controller": {"model": str(model_dir)}, "nmpc": {"model": str(model_dir)},
            "player": {"bag": str(bag)},
            "recorder": {"output": str(tmp_path / "bag")}}.get(stem, {})


def test_every_shipped_config_file_is_accepted(tmp_path: Path, ros_context,
                                               engine_model_dir) -> None:
    import yaml

    from diesel_ros.nodes.parameters import NODE_NAMES, check_undeclared, overrides

    files = sorted(CONFIG.glob("*.yaml"))
    assert {f.stem for f in files} <= set(NODE_NAMES)
    for path in files:
        section = yaml.safe_load(path.read_text())[path.stem]["ros__parameters"]
        values = {**section, **_required(path.stem, tmp_path, engine_model_dir)}
        node = _factory(path.stem)(context=ros_context, parameter_overrides=overrides(**values))
        try:
            check_undeclared(node)  # every key of the file is a parameter of the node
        finally:
            if hasattr(node, "close"):
                node.close()
            node.destroy_node()
