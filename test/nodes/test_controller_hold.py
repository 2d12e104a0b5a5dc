"""Controller and baseline nodes when engine samples stop: hold, learn nothing, resume."""

from __future__ import annotations

import math
import time

from std_msgs.msg import Float64
from test_controller_nodes import FakeLoop, _matched

from diesel_ros import topics
from diesel_ros.nodes.baseline import INPUTS as BASELINE_INPUTS
from diesel_ros.nodes.baseline import BaselineNode
from diesel_ros.nodes.controller import ControllerNode
from diesel_ros.nodes.parameters import overrides


def _wait(executor, spin, seconds: float) -> None:
    until = time.monotonic() + seconds
    spin(executor, lambda: time.monotonic() > until, timeout=seconds + 5)


def _start(executor, spin, ros_context, node, inputs=None):
    loop = FakeLoop(ros_context)
    executor.add_node(node)
    executor.add_node(loop.node)
    matched = (lambda: _matched(loop)) if inputs is None else (lambda: all(
        loop.pubs[t].get_subscription_count() > 0 for t in inputs)
        and loop.node.count_publishers(topics.PUMP_POSITION) > 0)
    assert spin(executor, matched, timeout=10)
    return loop


def _send(loop, executor, spin, **values) -> float:
    n = len(loop.commands)
    loop.send(**values)
    assert spin(executor, lambda: len(loop.commands) > n, timeout=5)
    return loop.commands[-1]


def test_controller_holds_through_a_gap_and_does_not_learn_across_it(
        executor, spin, ros_context, engine_model_dir) -> None:
    node = ControllerNode(context=ros_context, parameter_overrides=overrides(
        model=str(engine_model_dir), eta_op=0.2, stale_periods=3))
    loop = _start(executor, spin, ros_context, node)
    for k in range(10):
        _send(loop, executor, spin, speed=1000.0 + 10 * k)
    weights = node.controller.weights.copy()
    held = loop.commands[-1]
    _wait(executor, spin, 0.8)  # silence: nothing sent, nothing learned
    assert (node.controller.weights == weights).all() and node.gaps == 0
    assert len(loop.commands) == 10 and node.command == held
    command = _send(loop, executor, spin, speed=1500.0)
    diag = node.controller.last_diagnostics
    assert node.gaps == 1 and diag.k == 0 and not diag.updated  # no update across the gap
    assert (node.controller.weights == weights).all()
    assert math.isfinite(command) and 0.0 <= command <= 1.0
    _send(loop, executor, spin, speed=1490.0)
    assert node.controller.last_diagnostics.k == 1 and node.gaps == 1  # resumed


def test_baseline_holds_through_a_gap_and_drops_a_sample_left_half_done(
        executor, spin, ros_context) -> None:
    node = BaselineNode(context=ros_context, parameter_overrides=overrides(stale_periods=3))
    loop = _start(executor, spin, ros_context, node, inputs=BASELINE_INPUTS)
    for _ in range(5):
        _send(loop, executor, spin, speed=1190.0, ref=1200.0)
    integral, held = node.controller.integral, loop.commands[-1]
    loop.pubs[topics.SPEED].publish(Float64(data=5000.0))  # a sample cut off half-way
    _wait(executor, spin, 0.8)
    assert node.controller.integral == integral and node.command == held
    assert node.gate.stale_topics(0.0) == []  # the half sample was given up,
    assert loop.commands[5:] == [held]  # and answered once with the held command
    samples = node.gate.samples
    command = _send(loop, executor, spin, speed=1190.0, ref=1200.0)
    assert node.gaps == 1 and node.gate.samples == samples + 1
    # governed from 1190 rpm, not from the 5000 rpm of the half sample (which gives 0)
    assert command > held and command - held < 0.05
