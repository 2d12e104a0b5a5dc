"""The tests a user's repository has for its controller node (docs/examples/my_controller.py).

They need nothing but the diesel_ros pytest plugin: installed with diesel_ros it is
active in every pytest run; from a source checkout run
``pytest docs/examples/test_my_controller.py -p diesel_ros.testing``.

Each run puts the governor in lockstep with the physics engine and the reference node
(the paper's Fig. 11 accelerations: 1000 rpm for 4 s, 1600 rpm for 6 s, then 2000 rpm) in
one process, on a DDS domain of this test process's own, localhost only. The figures are
the ones measured for the default gains (kp = 0.0015 per rpm, Ti = 0.4 s), with margins
that still catch a regression: without the anti-windup the 1600 rpm step overshoots by
59 rpm; with it, by 1.3 rpm.
"""

from __future__ import annotations

import numpy as np
import pytest
from my_controller import PIGovernor

from diesel_ros.testing import LoopRun, pump_for_speed, run_against_engine

N = 200  #: samples (20 s at Ts = 0.1 s): the whole profile plus 4 s at 2000 rpm
PLATEAUS = ((0, 40, 1000.0), (40, 100, 1600.0), (100, 200, 2000.0))  #: (first k, end k, rpm)
START = {"initial_command": pump_for_speed(1000.0)}  #: the integrator starts at rest too


@pytest.fixture(scope="module")
def run(diesel_domain_id: int) -> LoopRun:
    """One closed-loop run shared by the tests of this module (about 1 s)."""
    return run_against_engine(PIGovernor, N, node_params=START)


def test_answers_every_sample_once_within_the_pump_range(run: LoopRun) -> None:
    """One command per sample, every one finite and in [0, 1], none rejected."""
    assert run.n_samples == N and run.node.answered == N
    assert np.all(np.isfinite(run.pump_position)) and np.all(np.isfinite(run.speed))
    assert run.pump_position.min() >= 0.0 and run.pump_position.max() <= 1.0
    assert run.rejected == 0


def test_speed_tracks_each_plateau(run: LoopRun) -> None:
    """At rest on the first plateau; under 1 rpm off the reference at the end of each."""
    error = run.speed_ref - run.speed
    assert np.max(np.abs(error[:40])) < 0.5  # measured 0.0: starts and stays at rest
    for first, end, rpm in PLATEAUS:
        assert run.speed_ref[first] == rpm
        assert abs(error[end - 1]) < 1.0, f"{rpm} rpm plateau ends {error[end - 1]:.2f} rpm off"
        assert np.mean(np.abs(error[end - 10:end])) < 1.0  # the last second, measured < 0.01


def test_steps_settle_fast_without_overshoot(run: LoopRun) -> None:
    """Each step is within 10 rpm after 1.5 s and overshoots by less than 10 rpm."""
    for first, end, rpm in PLATEAUS[1:]:
        speed = run.speed[first:end]
        assert speed.max() - rpm < 10.0  # measured 1.3 and 2.4 rpm
        assert np.all(np.abs(speed[15:] - rpm) < 10.0)  # measured: within 0.6 s and 0.3 s


def test_closed_loop_metrics(run: LoopRun) -> None:
    """The metrics of diesel_ros.control.closed_loop_metrics, pinned to the measured run."""
    assert run.metrics["speed_rmse"] == pytest.approx(27.1, abs=2.5)
    assert run.metrics["speed_rmse_transient"] == pytest.approx(59.0, abs=5.0)
    # no smoke limiter in this governor: the accelerations smoke (peak measured 37.8 %)
    assert 30.0 < run.metrics["opacity_peak"] < 45.0


def test_integral_action_under_a_heavier_load(diesel_loop) -> None:
    """Load torque coefficient +14 %: the start dips, the plateaus still end on the reference."""
    heavy = diesel_loop(PIGovernor, N, node_params=START, load_c=0.02)
    error = heavy.speed_ref - heavy.speed
    assert np.max(error[:40]) > 30.0  # measured 61 rpm: the engine slows under the new load
    for _, end, rpm in PLATEAUS:
        assert abs(error[end - 1]) < 1.0, f"{rpm} rpm plateau ends {error[end - 1]:.2f} rpm off"
    assert heavy.pump_position[-1] > 0.65  # measured 0.697 (0.618 at the default load)
