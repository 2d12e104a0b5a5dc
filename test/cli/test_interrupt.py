"""Ctrl-C on the commands: "interrupted", exit 130, bags closed, no traceback or warning."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from diesel_ros.bag import read_signals
from diesel_ros.system.processes import executable

ROOT = Path(__file__).resolve().parents[2]


def _start(argv: list[str], env: dict[str, str]) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, "-m", "diesel_ros", *argv], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)


def _wait_for(proc: subprocess.Popen[str], text: str, timeout: float = 60.0) -> str:
    seen, deadline = "", time.monotonic() + timeout
    assert proc.stderr is not None
    while time.monotonic() < deadline:
        line = proc.stderr.readline()
        if not line:
            break
        seen += line
        if text in line:
            return seen
    raise AssertionError(f"never saw {text!r}: {seen}")


@pytest.mark.parametrize("after", [0.0, 0.4, 1.2])
def test_ctrl_c_on_record_closes_the_bag(tmp_path: Path, ros_env, after: float) -> None:
    bag = tmp_path / "bag"
    proc = _start(["record", "--out", str(bag), "--duration", "5000"], ros_env)
    try:
        seen = _wait_for(proc, "engine started")
        time.sleep(after)
        os.killpg(proc.pid, signal.SIGINT)  # as a terminal does: the whole group
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    err = seen + err
    assert proc.returncode == 130, err
    assert "interrupted" in err and "Traceback" not in err and "Error" not in err, err
    if not bag.exists():  # stopped before the first sample: nothing kept, nothing left
        assert list(tmp_path.iterdir()) == []
        return
    data = read_signals(bag)  # closed: it reads, with whole samples from k = 0
    assert data.n_samples >= 1 and len(data.signals["speed"]) == data.n_samples
    assert f"({data.n_samples} samples recorded)" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bag"]


@pytest.mark.skipif(not Path(executable("engine")).exists(),
                    reason="loop --processes runs the installed executables (make install)")
def test_ctrl_c_on_loop_processes_is_quiet(tmp_path: Path, ros_env) -> None:
    profile = tmp_path / "p.yaml"
    profile.write_text("sample_time: 0.1\ninitial_speed: 1000\nsegments:\n"
                       "  - {hold: 600}\n")
    proc = _start(["loop", "--processes", "--controller", "baseline", "--profile",
                   str(profile)], ros_env)
    try:
        seen = _wait_for(proc, "engine started")
        time.sleep(2.0)
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    err = seen + err
    assert proc.returncode == 130, err
    assert "interrupted" in err and "never awaited" not in err and "Traceback" not in err, err


def test_safe_interrupt_raises_at_the_loop_and_keeps_an_outer_alarm() -> None:
    """Where each KeyboardInterrupt comes from is read from its traceback, not timed.

    At the session loop it is raised by ``safe_point`` (its next call), in a loop with no
    safe point by the fallback alarm's handler; how long either takes depends on the
    load of the machine, which a test must not.
    """
    from diesel_ros.cli._run import SafeInterrupt
    from diesel_ros.system.session import LocalSession

    fired: list[int] = []
    previous = signal.signal(signal.SIGALRM, lambda s, f: fired.append(s))
    sigint_before = signal.getsignal(signal.SIGINT)  # SIG_IGN in a background job
    signal.setitimer(signal.ITIMER_REAL, 120.0)
    try:
        with LocalSession() as session:
            with pytest.raises(KeyboardInterrupt) as at_loop, SafeInterrupt() as guard:
                os.kill(os.getpid(), signal.SIGINT)
                os.kill(os.getpid(), signal.SIGINT)  # a second one is ignored
                session.spin_until(lambda: False, timeout=60.0)  # raised at its call
            assert at_loop.traceback[-1].name == "safe_point"  # not the fallback alarm
        assert guard.requested == signal.SIGINT
        # given back, counting down from where it was: not cleared, not the fallback's 3 s
        assert 3.0 < signal.getitimer(signal.ITIMER_REAL)[0] <= 120.0
        assert signal.getsignal(signal.SIGINT) == sigint_before  # given back, not left ignored
        with pytest.raises(KeyboardInterrupt) as by_alarm, SafeInterrupt():
            os.kill(os.getpid(), signal.SIGINT)
            sent = time.monotonic()
            while time.monotonic() - sent < 60.0:  # no safe call here: the fallback
                sum(range(100))
        assert by_alarm.traceback[-1].name == "_on_alarm"
        assert time.monotonic() - sent >= 2.5  # not before the fallback's 3 s (load only delays)
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, previous)
    assert fired == []
