"""docs/examples: the user's controller node and the user's tests of it, as a user runs them.

* The example's tests run in a fresh pytest process from a copy of the two files (a user's
  repository: no diesel_ros conftest, only the plugin).
* ``python docs/examples/my_controller.py`` runs, and exits 0 on Ctrl-C.
* Engine, reference and the example as three processes (three terminals, docs/ROS.md) give
  the very samples the in-process run gives.
"""

from __future__ import annotations

import shutil
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from diesel_ros import topics
from diesel_ros.system.probe import Probe
from diesel_ros.testing import pump_for_speed, run_against_engine

REPO = Path(__file__).resolve().parents[2]
EXAMPLES = REPO / "docs" / "examples"
sys.path.insert(0, str(EXAMPLES))
from my_controller import PIGovernor  # noqa: E402


def _env(base: dict[str, str]) -> dict[str, str]:
    env = dict(base)
    env["PYTHONPATH"] = str(REPO)  # this checkout's diesel_ros, not an installed one
    env.pop("PYTEST_ADDOPTS", None)
    return env


def test_the_example_tests_pass_in_a_users_repository(tmp_path: Path, diesel_env) -> None:
    repo = tmp_path / "my_repo"
    repo.mkdir()
    for name in ("my_controller.py", "test_my_controller.py"):
        shutil.copy(EXAMPLES / name, repo / name)
    env = _env(diesel_env)
    env.pop("ROS_DOMAIN_ID")  # the user's test process claims a domain of its own
    result = subprocess.run(
        [sys.executable, "-m", "pytest", "-p", "diesel_ros.testing", "-p", "no:cacheprovider",
         "-q", "test_my_controller.py"],
        cwd=repo, env=env, capture_output=True, text=True, timeout=240)
    assert result.returncode == 0, result.stdout[-4000:] + result.stderr[-2000:]
    assert "5 passed" in result.stdout, result.stdout[-2000:]


def _start(args: list[str], env: dict[str, str]) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, *args], cwd=REPO, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _stop(procs: list[subprocess.Popen]) -> list[tuple[int, str]]:
    for proc in procs:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
    return [(proc.wait(timeout=20), proc.communicate()[0]) for proc in procs]


def test_three_processes_give_the_in_process_samples(
        diesel_env, diesel_context, diesel_executor, diesel_spin) -> None:
    """engine, reference and my_controller.py each in its own process, lockstep."""
    n, start = 60, pump_for_speed(1000.0)
    env = _env(diesel_env)
    probe = Probe(context=diesel_context)
    diesel_executor.add_node(probe)
    procs = [
        _start(["docs/examples/my_controller.py", "--ros-args",
                "-p", f"initial_command:={start}"], env),
        _start(["-m", "diesel_ros.nodes.reference"], env),
    ]
    try:
        # DDS discovery between processes can take seconds: the engine waits only for its
        # own matches, so the observer here first waits to see the controller.
        assert diesel_spin(diesel_executor,
                           lambda: probe.count_publishers(topics.PUMP_POSITION) > 0, 30.0)
        procs.append(_start(["-m", "diesel_ros.nodes.engine", "--ros-args",
                             "-p", "mode:=lockstep", "-p", f"max_samples:={n}",
                             "-p", f"initial_pump_position:={start}",
                             "-p", "wait_for_subscribers:=2"], env))
        done = diesel_spin(diesel_executor, lambda: probe.samples_seen(0.1) >= n, 60.0)
        diesel_spin(diesel_executor, lambda: len(probe.values[topics.PUMP_POSITION]) >= n, 2.0)
    finally:
        ends = _stop(procs)
    assert done, f"{probe.samples_seen(0.1)} samples; " + "\n".join(out for _, out in ends)
    assert [rc for rc, _ in ends] == [0, 0, 0], ends  # Ctrl-C: every node exits 0
    # An observer in another process may match a topic late and miss its first messages
    # (the engine waits for its /engine/speed subscription only): compare the tails.
    seen = probe.signals()
    same = run_against_engine(PIGovernor, n, node_params={"initial_command": start})
    for name in ("speed", "opacity", "pump_position"):
        tail = seen[name][-n:]
        assert len(tail) >= n - 5, (name, len(tail))
        np.testing.assert_array_equal(tail, same.signals[name][n - len(tail):], err_msg=name)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_the_example_runs_as_a_script_and_exits_0(diesel_env, sig) -> None:
    proc = _start(["docs/examples/my_controller.py", "--ros-args", "-p", "kp:=0.002"],
                  _env(diesel_env))
    try:
        with pytest.raises(subprocess.TimeoutExpired):
            proc.wait(timeout=2.0)  # spinning, waiting for the engine
    finally:
        proc.send_signal(sig)
        out, _ = proc.communicate(timeout=20)
    assert proc.returncode == 0, out
    assert "Traceback" not in out


def test_the_driver_example_answers_as_the_hand_written_one(diesel_loop) -> None:
    """docs/examples/my_driver.py (on DriverNode) gives the hand-written governor's run."""
    from my_driver import MyDriver

    hand = diesel_loop(PIGovernor, 120)
    driver = diesel_loop(MyDriver, 120)
    np.testing.assert_array_equal(driver.pump_position, hand.pump_position)
    assert driver.node.samples == 120 and driver.node.rejected == 0
