"""``ros2 run diesel_ros controller`` / ``nmpc`` with no parameter: the shipped model.

As under ``closed_loop.launch.py``, the model-based controllers start on
``share/diesel_ros/models/default`` when ``model:=`` is not given, say so in their log,
and stop with exit code 0 on Ctrl-C. The installed executables are run (``make install``).
"""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from diesel_ros.share import default_model

LIB = Path(sys.prefix) / "lib" / "diesel_ros"


@pytest.mark.skipif(not (LIB / "controller").exists(),
                    reason="the installed executables (make install)")
@pytest.mark.parametrize("name", ["controller", "nmpc"])
def test_model_controller_starts_on_the_shipped_model(name: str, ros_env,
                                                      tmp_path: Path) -> None:
    proc = subprocess.Popen([str(LIB / name)], env=ros_env, cwd=tmp_path,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    assert proc.stdout is not None
    seen, deadline = "", time.monotonic() + 60.0
    try:
        while time.monotonic() < deadline and f"{name} started" not in seen:
            line = proc.stdout.readline()
            if not line:
                break
            seen += line
    finally:
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=20)
    seen += out
    model = default_model()
    assert f"{name} started: model {model}" in seen, seen
    assert f"no model:= given: using the model shipped in the package, {model}" in seen
    assert proc.returncode == 0, seen
