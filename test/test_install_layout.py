"""The installed layout that ``ros2 run diesel_ros NAME`` relies on, in the pip install.

ros2run finds ``<prefix>/lib/diesel_ros/NAME`` where ``<prefix>`` is the AMENT_PREFIX_PATH
entry holding the package marker. The Makefile installs the package into the venv, so
the venv is that prefix here; each executable must start a node and end cleanly.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

EXECUTABLES = ("engine", "excitation", "reference", "controller", "baseline", "recorder",
               "player", "nmpc")


def _prefix() -> Path:
    from ament_index_python.packages import get_package_prefix

    return Path(get_package_prefix("diesel_ros"))


def test_marker_and_manifest_installed() -> None:
    prefix = _prefix()
    assert prefix == Path(sys.prefix)
    assert (prefix / "share/ament_index/resource_index/packages/diesel_ros").is_file()
    manifest = (prefix / "share/diesel_ros/package.xml").read_text()
    assert "<build_type>ament_python</build_type>" in manifest
    for name in EXECUTABLES:
        exe = prefix / "lib" / "diesel_ros" / name
        assert exe.is_file() and os.access(exe, os.X_OK), exe


def _extra_args(name: str, tmp_path: Path, model: Path) -> list[str]:
    if name == "recorder":
        return ["-p", f"output:={tmp_path / 'bag'}"]
    if name == "player":
        return ["-p", f"bag:={_sample_bag()}"]
    if name in ("controller", "nmpc"):
        return ["--params-file", str(CONFIG / f"{name}.yaml"), "-p", f"model:={model}"]
    if name in ("engine", "reference", "excitation", "baseline"):
        return ["--params-file", str(CONFIG / f"{name}.yaml")]
    return []


CONFIG = Path(__file__).resolve().parent.parent / "config"


def _sample_bag() -> Path:
    return Path(__file__).resolve().parent.parent / "bags" / "validation"


STOPS = {"sigint": (signal.SIGINT,), "sigint-twice": (signal.SIGINT, signal.SIGINT),
         "sigterm": (signal.SIGTERM,)}


@pytest.mark.parametrize("stop", list(STOPS))
@pytest.mark.parametrize("name", EXECUTABLES)
def test_each_executable_starts_and_stops(name: str, stop: str, ros_env: dict[str, str],
                                          tmp_path: Path, engine_model_dir: Path) -> None:
    """Ctrl-C, Ctrl-C under ros2 launch (two SIGINTs), SIGTERM: exit 0, no traceback."""
    if name == "player" and not _sample_bag().exists():
        pytest.skip("no sample bag shipped yet")
    exe = _prefix() / "lib" / "diesel_ros" / name
    args = _extra_args(name, tmp_path, engine_model_dir)
    proc = subprocess.Popen([str(exe), "--ros-args", *args],
                            env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)
    deadline = time.monotonic() + 30
    lines: list[str] = []
    assert proc.stdout is not None
    os.set_blocking(proc.stdout.fileno(), False)
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            chunk = proc.stdout.readline()
            if chunk:
                lines.append(chunk)
                if "started" in chunk:
                    break
            else:
                time.sleep(0.05)
        assert any("started" in line for line in lines), "".join(lines)
    finally:
        for sig in STOPS[stop]:
            if proc.poll() is None:
                proc.send_signal(sig)
                time.sleep(0.05)
        try:
            rest, _ = proc.communicate(timeout=15)
        except subprocess.TimeoutExpired:
            proc.kill()
            rest, _ = proc.communicate()
    out = "".join(lines) + (rest or "")
    assert proc.returncode == 0, out
    assert "Traceback" not in out and "Failed to publish" not in out, out
    if name == "recorder":
        assert (tmp_path / "bag" / "metadata.yaml").is_file(), out
