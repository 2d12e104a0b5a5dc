"""Launch arguments (``ros2 launch diesel_ros ... name:=value``) under generated values.

The three launch files turn their argument strings into per-node parameters with
:mod:`diesel_ros.system.launching`; each case ends in those parameters (every value a
ROS parameter type, every number finite) or one :class:`LaunchArgumentError`, or a
``FileFormatError`` when the ``model`` named is a damaged model directory.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

from fuzzing import case_limits, examples
from hypothesis import given
from hypothesis import strategies as st

from diesel_ros.fileformat import FileFormatError
from diesel_ros.system.launching import (
    CLOSED_LOOP_ARGUMENTS,
    RECORD_ARGUMENTS,
    REPLAY_ARGUMENTS,
    LaunchArgumentError,
    closed_loop_parameters,
    record_parameters,
    replay_parameters,
)

ROOT = Path(__file__).resolve().parents[2]
FILES: dict[str, tuple[dict[str, tuple[str, str]], Callable[[dict[str, str]], object]]] = {
    "closed_loop": (CLOSED_LOOP_ARGUMENTS, closed_loop_parameters),
    "record": (RECORD_ARGUMENTS, record_parameters),
    "replay": (REPLAY_ARGUMENTS, replay_parameters),
}
#: What a user may type after ``name:=``: the valid words, near misses, numbers, paths.
TEXT = st.one_of(
    st.sampled_from(["", " ", "true", "True", "TRUE", "1", "0", "false", "yes", "neural",
                     "baseline", "nmpc", "physics", "realtime", "lockstep", "timed", "aprbs",
                     "chirp", "Neural", "nan", "inf", "-inf", "1e400", "-1", "0.0", "1e-300",
                     "1e6", "1e7", "2147483647", "2147483648", "0x10", "1_0", "²", "\x00",
                     str(ROOT / "models" / "default"), str(ROOT / "bags" / "validation"),
                     str(ROOT / "config" / "profiles" / "fig11.yaml"), "/", "/dev/null",
                     "/nonexistent/dir", str(ROOT / "models")]),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.text(max_size=8))


def _plain(value: object) -> bool:
    """A value a ROS parameter can hold: bool, int, finite float, str, or a list of them."""
    if isinstance(value, list):
        return all(_plain(v) for v in value)
    if isinstance(value, float):
        return math.isfinite(value)
    return isinstance(value, (bool, int, str))


@examples(80)
@given(launch=st.sampled_from(sorted(FILES)), data=st.data())
def test_generated_launch_arguments_give_parameters_or_one_error(launch: str,
                                                                 data: st.DataObject) -> None:
    arguments, parameters = FILES[launch]
    values = {name: default for name, (default, _) in arguments.items()}
    for name in data.draw(st.lists(st.sampled_from(sorted(arguments)), max_size=4)):
        values[name] = data.draw(TEXT, label=name)
    with case_limits():
        try:
            nodes = parameters(values)
        except (LaunchArgumentError, FileFormatError) as exc:
            assert str(exc).strip()
            return
    assert isinstance(nodes, dict) and nodes
    for node, params in nodes.items():
        assert isinstance(node, str) and isinstance(params, dict)
        bad = {k: v for k, v in params.items() if not _plain(v)}
        assert not bad, f"{node}: {bad}"
