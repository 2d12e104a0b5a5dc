"""Node parameters under generated ``--ros-args``: ``-p`` overrides and ``--params-file`` YAML.

Each case starts a node the way its executable does (:func:`run_node`, on the process's
default context) and stops it at once: exit code 0, or 2 with exactly one ``error:`` line
on stderr (rcl may log its own ``[ERROR] [rcl]`` line beside it), never a traceback.
"""

from __future__ import annotations

import signal
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
import yaml
from fuzzing import JSON_VALUES, case_limits, examples
from hypothesis import given
from hypothesis import strategies as st

from diesel_ros.nodes.runtime import run_node

ROOT = Path(__file__).resolve().parents[2]
NODES = ["engine", "baseline", "reference", "excitation", "controller"]
#: Parameters a node cannot start without, given ahead of the generated arguments.
REQUIRED = {"controller": ["-p", f"model:={ROOT / 'models' / 'default'}"]}


def _node_class(name: str) -> type:
    from diesel_ros.nodes.baseline import BaselineNode
    from diesel_ros.nodes.controller import ControllerNode
    from diesel_ros.nodes.engine import EngineNode
    from diesel_ros.nodes.excitation import ExcitationNode
    from diesel_ros.nodes.reference import ReferenceNode

    return {"engine": EngineNode, "baseline": BaselineNode, "reference": ReferenceNode,
            "excitation": ExcitationNode, "controller": ControllerNode}[name]


def _stopping(cls: type) -> Callable[[], Any]:
    """The node's factory, which asks the node to stop as soon as it is built.

    SIGINT is how a user stops an executable; run_node's handler only notes it, so the
    spin loop ends before its first turn and the node is finalized and destroyed.
    """
    def factory() -> Any:
        node = cls()
        signal.raise_signal(signal.SIGINT)
        return node

    return factory


def _run(name: str, ros_args: list[str], capfd: pytest.CaptureFixture[str]) -> None:
    """One case: the executable's start with ``ros_args``; 0, or 2 and one error line."""
    argv = [name, "--ros-args", *REQUIRED.get(name, []), *ros_args]
    handlers = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    capfd.readouterr()
    try:
        with case_limits(30):
            code = run_node(_stopping(_node_class(name)), argv)
    finally:
        for sig, handler in handlers.items():  # run_node leaves them ignored after a stop
            signal.signal(sig, handler)
    err = capfd.readouterr().err
    assert "Traceback" not in err, err
    errors = [line for line in err.splitlines() if line.startswith("error: ")]
    assert (code, len(errors)) in ((0, 0), (2, 1)), (code, err)


@pytest.fixture(scope="module")
def declared() -> dict[str, list[str]]:
    """Each node's declared parameter names, from an instance on a private context."""
    import rclpy

    names = {}
    for name in NODES:
        context = rclpy.Context()
        rclpy.init(args=["x", "--ros-args", *REQUIRED.get(name, [])], context=context)
        try:
            node = _node_class(name)(context=context)
            names[name] = sorted(node._parameters)
            node.destroy_node()
        finally:
            context.try_shutdown()
    return names


#: Values as a user types them after ``:=`` (YAML scalars, lists, junk).
VALUES = st.one_of(
    st.sampled_from(["0", "1", "-1", "0.5", "1e400", "-1e400", "nan", ".nan", ".inf", "-.inf",
                     "true", "False", "[]", "[1, 2]", "[1.0, nan]", "['a']", "{}", "{a: 1}",
                     "", "'", '"', "[", "~", "null", "realtime", "lockstep", "events",
                     "0x10", "1_000", "9" * 30, "²", "a:=b", "[1, 'a']"]),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(-2**70, 2**70).map(str),
    st.text(max_size=8))


def _names(declared: list[str]) -> st.SearchStrategy[str]:
    return st.one_of(st.sampled_from(declared), st.sampled_from(declared).map(lambda n: n + "x"),
                     st.text(min_size=1, max_size=6))


@examples(60)
@given(name=st.sampled_from(NODES), data=st.data())
def test_generated_overrides_start_or_are_refused(declared, capfd, name: str,
                                                  data: st.DataObject) -> None:
    pairs = data.draw(st.lists(st.tuples(_names(declared[name]), VALUES), max_size=3))
    ros_args = [a for key, value in pairs for a in ("-p", f"{key}:={value}")]
    if data.draw(st.booleans()):  # stray tokens where rcl expects its own
        ros_args += data.draw(st.lists(st.sampled_from(
            ["-p", "--params-file", "-r", "--log-level", "--", "--ros-args", ":=", "x:="]),
            max_size=2))
    _run(name, ros_args, capfd)


@examples(50)
@given(name=st.sampled_from(NODES), data=st.data())
def test_generated_params_files_start_or_are_refused(tmp_path: Path, declared, capfd,
                                                     name: str, data: st.DataObject) -> None:
    keys = _names(declared[name])
    params = data.draw(st.dictionaries(keys, st.one_of(JSON_VALUES, VALUES), max_size=3))
    section = data.draw(st.sampled_from([name, f"/{name}", "/**", "engin", "contoller", "x"]))
    doc: Any = {section: {"ros__parameters": params}}
    if data.draw(st.integers(0, 3)) == 0:
        doc = data.draw(st.one_of(JSON_VALUES, st.just({section: params})))
    path = tmp_path / "params.yaml"
    path.write_text(yaml.safe_dump(doc, allow_unicode=True))
    _run(name, ["--params-file", str(path)], capfd)


@examples(30)
@given(name=st.sampled_from(NODES),
       data=st.one_of(st.binary(max_size=120),
                      st.sampled_from([b"\xff\xfe", b"[" * 3000, b"engine: " + b"{a: " * 2000,
                                       b"engine:\n  ros__parameters:\n    mode: \xff",
                                       b"/**:\n  ros__parameters:\n    " + b"[" * 600,
                                       b"engine:\n  ros__parameters: &a\n    x: *a"])))
def test_params_file_bytes_start_or_are_refused(tmp_path: Path, capfd, name: str,
                                                data: bytes) -> None:
    path = tmp_path / "params.yaml"
    path.write_bytes(data)
    _run(name, ["--params-file", str(path)], capfd)


@pytest.mark.parametrize("stray", [["foo"], [":="], ["-p", "mode:=lockstep", "x"]])
def test_a_stray_ros_args_token_is_one_error(capfd, stray: list[str]) -> None:
    """What the fuzzer found: rcl's UnknownROSArgsError escaped run_node as a traceback."""
    _run("baseline", stray, capfd)
