"""The controller registry: one entry per kind, each matching its node; unknown is an error."""

from __future__ import annotations

from pathlib import Path

import pytest

from diesel_ros.nodes.parameters import overrides
from diesel_ros.signals.reference import acceleration_profile
from diesel_ros.system.controllers import (
    CONTROLLERS,
    ControllerKind,
    UnknownControllerError,
    controller_entry,
    model_controllers,
)
from diesel_ros.system.loop import LoopSpec, at_rest, loop_parameters
from diesel_ros.system.session import LocalSession


def test_every_kind_has_one_entry() -> None:
    assert set(CONTROLLERS) == set(ControllerKind)
    assert [e.node for e in CONTROLLERS.values()] == ["controller", "baseline", "nmpc"]
    assert model_controllers() == (ControllerKind.NEURAL, ControllerKind.NMPC)
    assert controller_entry("nmpc") is controller_entry(ControllerKind.NMPC)


@pytest.mark.parametrize("kind", list(ControllerKind))
def test_an_entry_is_what_its_node_declares(kind: ControllerKind, engine_model_dir) -> None:
    """The loop's parameters, the at-rest one and the knob are parameters of the node."""
    profile = acceleration_profile()
    spec = LoopSpec(n_samples=10, controller=kind, model=Path(engine_model_dir),
                    **at_rest(profile, kind))
    entry = controller_entry(kind)
    params = loop_parameters(spec)[entry.node]
    assert entry.at_rest_parameter in params
    with LocalSession() as session:
        node = session.add(entry.node_class(), parameter_overrides=overrides(**params))
        assert node.get_name() == entry.node
        for name in (*params, entry.knob):
            assert node.has_parameter(name), f"{entry.node} has no parameter {name}"
        assert node.has_parameter("model") == entry.needs_model
        assert node.command == pytest.approx(params[entry.at_rest_parameter])  # at rest


def test_an_unknown_kind_is_one_clear_error_everywhere() -> None:
    message = r"unknown controller 'pid': the known ones are neural, baseline, nmpc"
    with pytest.raises(UnknownControllerError, match=message):
        controller_entry("pid")
    with pytest.raises(UnknownControllerError, match=message):
        LoopSpec(controller="pid")  # never silently the baseline
    with pytest.raises(UnknownControllerError, match=message):
        at_rest(acceleration_profile(), "pid")
    with pytest.raises(ValueError, match="plant must be one of physics, neural"):
        LoopSpec(plant="hybrid")
