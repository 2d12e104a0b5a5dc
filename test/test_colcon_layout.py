"""The package also builds as a ROS 2 workspace package with colcon (ament_python).

Under colcon, setup.cfg puts the console scripts in ``lib/diesel_ros`` and no wheel is
built, so the pip shims must not be installed over them.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from test_install_layout import EXECUTABLES

ROOT = Path(__file__).resolve().parent.parent
SOURCES = ("package.xml", "setup.py", "setup.cfg", "resource", "diesel_ros", "config", "launch")


@pytest.fixture(scope="module")
def colcon_install(tmp_path_factory: pytest.TempPathFactory) -> Path:
    colcon = Path(sys.prefix) / "bin" / "colcon"
    if not colcon.exists():
        pytest.skip("colcon is not installed in this environment")
    ws = tmp_path_factory.mktemp("ws")
    pkg = ws / "src" / "diesel_ros"
    pkg.mkdir(parents=True)
    for name in SOURCES:
        src = ROOT / name
        if src.is_dir():
            shutil.copytree(src, pkg / name, ignore=shutil.ignore_patterns("__pycache__"))
        elif src.exists():
            shutil.copy2(src, pkg / name)
    env = dict(os.environ, COLCON_HOME=str(ws / ".colcon"))
    run = subprocess.run([str(colcon), "build"], cwd=ws, env=env, capture_output=True,
                         text=True, timeout=240)
    assert run.returncode == 0, run.stdout + run.stderr
    return ws / "install" / "diesel_ros"


def test_colcon_installs_console_scripts_not_shims(colcon_install: Path) -> None:
    marker = colcon_install / "share/ament_index/resource_index/packages/diesel_ros"
    assert marker.is_file()
    assert (colcon_install / "share/diesel_ros/package.xml").is_file()
    for name in EXECUTABLES:
        exe = colcon_install / "lib" / "diesel_ros" / name
        head = exe.read_text().splitlines()[0]
        assert head.startswith("#!") and "python" in head, f"{exe} is not a console script"


def test_colcon_engine_runs(colcon_install: Path, ros_env: dict[str, str]) -> None:
    site = next((colcon_install / "lib").glob("python3*/site-packages"))
    env = dict(ros_env, PYTHONPATH=str(site),
               AMENT_PREFIX_PATH=f"{colcon_install}{os.pathsep}{sys.prefix}")
    exe = colcon_install / "lib" / "diesel_ros" / "engine"
    code = ("import diesel_ros.nodes.engine as e, pathlib; "
            f"assert pathlib.Path(e.__file__).is_relative_to({str(site)!r}), e.__file__")
    check = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                           text=True, timeout=60, cwd=colcon_install)
    assert check.returncode == 0, check.stderr
    proc = subprocess.run([str(exe), "--ros-args", "-p", "mode:=bogus"], env=env,
                          capture_output=True, text=True, timeout=60)
    # A bad parameter ends with a clear message and exit 2: the executable itself ran.
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert "mode" in proc.stderr
