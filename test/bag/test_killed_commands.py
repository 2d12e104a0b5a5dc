"""Every command that records, killed with SIGKILL mid-run, leaves its bags where named.

``record``, ``loop --bag``, ``sweep``, ``compare`` and ``demo`` write their recordings at
the path the user gave from the first message (cli/_run.py, ``recording_directory``).
Each is started here as a user would start it, killed with SIGKILL (its whole process
group, workers included: the OOM killer or a power cut leave no time to close anything)
right after it reports a sample count on stderr, and ``diesel-ros bag recover OUT`` must
then give back at least 99 % of that count in the bag being written; bags closed before
the kill stay whole. The count a command reports is what its probe (or excitation) saw;
at most one more sample can be in flight to the recorder, which the bound allows.
"""

from __future__ import annotations

import contextlib
import os
import re
import signal
import subprocess
import sys
import threading
from collections.abc import Callable
from pathlib import Path

import pytest

from diesel_ros.bag import bag_directories, bag_info, read_signals
from diesel_ros.cli import main
from diesel_ros.system.share import default_model
from diesel_ros.topics import SIGNAL_OF_TOPIC

ROOT = Path(__file__).resolve().parents[2]
PROGRESS = re.compile(r"^(?P<label>.*): (?P<done>\d+)/(?P<total>\d+) \(\d+ %\)$")
#: A profile of 60 s (601 samples): long enough that 1 % of a run is several samples.
PROFILE = ("initial_speed: 1000\nsegments:\n  - {hold: 1.0}\n  - {step: 1500, hold: 20.0}\n"
           "  - {step: 1200, hold: 20.0}\n  - {step: 1600, hold: 19.0}\n")


def _progress(label: str, fraction: float) -> Callable[[str], int | None]:
    """A trigger: the count of the first progress line of ``label`` past ``fraction``."""
    def trigger(line: str) -> int | None:
        m = PROGRESS.match(line.strip())
        if m and label in m["label"] and int(m["done"]) >= fraction * int(m["total"]):
            return int(m["done"])
        return None
    return trigger


def _kill_when(argv: list[str], env: dict[str, str],
               trigger: Callable[[str], int | None], timeout: float = 400.0) -> int:
    """Run ``diesel-ros ARGV``; SIGKILL its process group when ``trigger`` gives a count."""
    proc = subprocess.Popen([sys.executable, "-m", "diesel_ros", *argv], cwd=ROOT,
                            env=dict(env, PYTHONUNBUFFERED="1"), stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)

    def kill() -> None:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)

    timer = threading.Timer(timeout, kill)
    timer.start()
    seen: list[str] = []
    done: int | None = None
    try:
        assert proc.stderr is not None
        for line in proc.stderr:
            seen.append(line)
            done = trigger(line)
            if done is not None:
                kill()
                break
    finally:
        timer.cancel()
        kill()
        proc.wait(timeout=60)
    assert done is not None, "no kill point reached:\n" + "".join(seen[-40:])
    assert proc.returncode == -signal.SIGKILL
    return done


def _recover(out: Path, capsys: pytest.CaptureFixture[str]) -> dict[Path, int]:
    """``diesel-ros bag recover OUT``; the complete samples of each bag found there."""
    assert out.is_dir(), f"nothing at the named path {out}"
    assert not list(out.parent.glob(f".{out.name}.*")), "a hidden copy beside the output"
    capsys.readouterr()
    code = main(["bag", "recover", str(out)])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    return {bag: _samples(bag) for bag in bag_directories(out)}


def _samples(bag: Path) -> int:
    """The complete samples of ``bag``; 0 when it was killed before its first chunk.

    A command that records several bags in turn (``compare``) may be killed just after
    opening the next one: recovery rightly leaves that bag empty, and ``read_signals``
    refuses a bag with nothing on the signal topics.
    """
    if not any(t.count for t in bag_info(bag).topics if t.name in SIGNAL_OF_TOPIC):
        return 0
    return read_signals(bag).n_samples


def _closed_bags(out: Path) -> dict[Path, int]:
    """Bags that were closed before the kill (metadata.yaml written), with their samples."""
    return {bag: _samples(bag) for bag in bag_directories(out)
            if (bag / "metadata.yaml").is_file()}


def test_record(tmp_path: Path, ros_env: dict[str, str],
                capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "ident"
    done = _kill_when(["record", "--out", str(out), "--duration", "120"], ros_env,
                      _progress("record", 0.5))
    recovered = _recover(out, capsys)
    assert list(recovered) == [out]
    assert done >= 600 and recovered[out] >= 0.99 * done - 1, (done, recovered)
    # the rule stays: the killed recording is there, so a new run is refused without --force
    assert main(["record", "--out", str(out), "--duration", "1"]) == 2
    assert "exists" in capsys.readouterr().err


def test_loop_bag(tmp_path: Path, ros_env: dict[str, str],
                  capsys: pytest.CaptureFixture[str]) -> None:
    profile = tmp_path / "long.yaml"
    profile.write_text(PROFILE)
    out = tmp_path / "loop"
    done = _kill_when(["loop", "--controller", "baseline", "--profile", str(profile),
                       "--passes", "2", "--bag", str(out)], ros_env, _progress("", 0.5))
    recovered = _recover(out, capsys)
    assert list(recovered) == [out]
    assert done >= 600 and recovered[out] >= 0.99 * done - 1, (done, recovered)


def test_sweep(tmp_path: Path, ros_env: dict[str, str],
               capsys: pytest.CaptureFixture[str]) -> None:
    profile = tmp_path / "long.yaml"
    profile.write_text(PROFILE)
    out = tmp_path / "sweep"
    done = _kill_when(["sweep", "--model", str(default_model()), "--profile", str(profile),
                       "--plants", "physics", "--eta-op", "0.2", "--max-passes", "1",
                       "--min-passes", "1", "--out", str(out)], ros_env,
                      _progress("neural_eta0.2 evaluation", 0.5))
    recovered = _recover(out, capsys)
    bag = out / "physics" / "neural_eta0.2" / "bag"
    assert list(recovered) == [bag]
    assert recovered[bag] >= 0.99 * done - 1, (done, recovered)


def test_compare(tmp_path: Path, ros_env: dict[str, str],
                 capsys: pytest.CaptureFixture[str]) -> None:
    """Killed once runs have finished: their bags are whole, the others recover."""
    profiles = tmp_path / "profiles"
    profiles.mkdir()
    step = "initial_speed: {0}\nsegments:\n  - {{hold: 0.5}}\n  - {{step: {1}, hold: 9.5}}\n"
    (profiles / "fig11.yaml").write_text(step.format(1000, 1500))
    (profiles / "training.yaml").write_text(step.format(1100, 1700))
    out = tmp_path / "compare"

    finished = re.compile(r"^\[(tuning|run) (?P<n>\d+)/\d+\]")

    def after_two_runs(line: str) -> int | None:
        m = finished.match(line)
        return int(m["n"]) if m and int(m["n"]) >= 2 else None

    # --route nodes: every run through the nodes, recorded (the default core route
    # records only the cross-check's runs, at the end)
    _kill_when(["compare", "--model", str(default_model()), "--quick", "--plants", "neural",
                "--profile-dir", str(profiles), "--workers", "2", "--route", "nodes",
                "--no-cross-check", "--out", str(out)], ros_env, after_two_runs)
    closed = _closed_bags(out)
    assert len(closed) >= 2, closed
    recovered = _recover(out, capsys)
    assert all(recovered[bag] == n == 101 for bag, n in closed.items()), (closed, recovered)
    assert set(closed) <= set(recovered)


def test_demo(tmp_path: Path, ros_env: dict[str, str],
              capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "demo"
    done = _kill_when(["demo", "--out", str(out), "--duration", "120", "--quick"], ros_env,
                      _progress("record", 0.5))
    recovered = _recover(out, capsys)
    bag = out / "identification"
    assert list(recovered) == [bag]
    assert recovered[bag] >= 0.99 * done - 1, (done, recovered)
