"""closed_loop.launch.py with controller:=nmpc: the nmpc node, its model and live weight."""

from __future__ import annotations

from pathlib import Path

import pytest

from diesel_ros.nodes.nmpc import NmpcNode
from diesel_ros.nodes.parameters import overrides
from diesel_ros.system.launching import (
    CLOSED_LOOP_ARGUMENTS,
    LaunchArgumentError,
    closed_loop_spec,
)
from diesel_ros.system.loop import loop_parameters
from diesel_ros.system.session import LocalSession
from diesel_ros.system.share import default_model


def _values(**kw: str) -> dict[str, str]:
    return {**{n: d for n, (d, _) in CLOSED_LOOP_ARGUMENTS.items()}, **kw}


def test_nmpc_launch_runs_the_nmpc_node_on_the_model(tmp_path: Path) -> None:
    spec = closed_loop_spec(_values(controller="nmpc", opacity_weight="3", mode="lockstep",
                                    bag=str(tmp_path / "bag")))
    assert spec.controller_node == "nmpc" and spec.model == default_model()
    params = loop_parameters(spec)
    assert "controller" not in params and "baseline" not in params
    assert params["nmpc"]["opacity_weight"] == 3.0
    with LocalSession() as session:  # every parameter the loop sets is one the node declares
        node = session.add(NmpcNode, parameter_overrides=overrides(**params["nmpc"]))
        assert all(node.has_parameter(k) for k in params["nmpc"])


@pytest.mark.parametrize("value", ["-1", "nan", "x"])
def test_bad_opacity_weight_is_a_clear_error(value: str) -> None:
    with pytest.raises(LaunchArgumentError, match="opacity_weight must be a number"):
        closed_loop_spec(_values(controller="nmpc", opacity_weight=value))
