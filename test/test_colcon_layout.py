"""The package also builds as a ROS 2 workspace package with colcon (ament_python).

Both colcon install kinds, ``colcon build`` and ``colcon build --symlink-install``, are
built from a copy of the sources and checked against what they promise
(:func:`test_install_layout.check_install`): console scripts in ``lib/diesel_ros`` (no
pip shims over them), and ``diesel-ros loop --processes`` from the colcon install starting
the nodes of that install, found through the ament index, not under ``sys.prefix``.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from test_install_layout import EXECUTABLES, check_install

ROOT = Path(__file__).resolve().parent.parent
SOURCES = ("package.xml", "setup.py", "setup.cfg", "resource", "diesel_ros", "config", "launch",
           "models")
#: colcon on this Python (its bin/colcon script may name another interpreter).
COLCON = [sys.executable, "-c",
          "import sys; from colcon_core.command import main; sys.argv[0] = 'colcon'; "
          "sys.exit(main())"]
KINDS = {"colcon": [], "colcon-symlink": ["--symlink-install"]}


@pytest.fixture(scope="module", params=list(KINDS))
def colcon_install(request: pytest.FixtureRequest,
                   tmp_path_factory: pytest.TempPathFactory) -> tuple[str, Path]:
    """(kind, ``install/diesel_ros``) of a fresh workspace built with that colcon kind."""
    try:
        import colcon_core  # noqa: F401
    except ImportError:
        pytest.skip("colcon is not installed in this environment")
    kind = request.param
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
    run = subprocess.run([*COLCON, "build", *KINDS[kind]], cwd=ws, env=env,
                         capture_output=True, text=True, timeout=240)
    assert run.returncode == 0, run.stdout + run.stderr
    return kind, ws / "install" / "diesel_ros"


def _sourced(install: Path, *cmd: str) -> list[str]:
    """``cmd`` run as a user runs it: after sourcing the workspace's ``install/setup.sh``.

    The environment it starts from keeps the venv on AMENT_PREFIX_PATH (the ROS 2 wheels'
    messages, as /opt/ros/DISTRO would be); the venv holds a pip install of the package
    too, so the overlay must win by order, as a sourced workspace does.
    """
    return ["sh", "-c", '. "$0" && exec "$@"', str(install.parent / "setup.sh"), *cmd]


def test_colcon_install_keeps_its_promises(colcon_install: tuple[str, Path]) -> None:
    kind, install = colcon_install
    assert check_install(install) == kind
    for name in EXECUTABLES:  # no pip shim over colcon's console script
        assert "exec " not in (install / "lib" / "diesel_ros" / name).read_text()


def test_colcon_engine_runs(colcon_install: tuple[str, Path], ros_env: dict[str, str]) -> None:
    kind, install = colcon_install
    code = ("import diesel_ros.nodes.engine as e, pathlib, sys; "
            "from diesel_ros.system.share import executable; "
            "print(pathlib.Path(e.__file__).resolve()); print(executable('engine'))")
    check = subprocess.run(_sourced(install, sys.executable, "-c", code), env=ros_env,
                           capture_output=True, text=True, timeout=60, cwd=install)
    assert check.returncode == 0, check.stderr
    module, exe = (Path(line) for line in check.stdout.split())
    assert exe == install / "lib" / "diesel_ros" / "engine"  # the overlay's, not the venv's
    if kind == "colcon":
        assert module.is_relative_to(install.resolve()), module
    else:  # --symlink-install: imported from the workspace's sources
        assert module.is_relative_to(install.parent.parent.resolve() / "src"), module
    proc = subprocess.run(_sourced(install, str(exe), "--ros-args", "-p", "mode:=bogus"),
                          env=ros_env, capture_output=True, text=True, timeout=60)
    # A bad parameter ends with a clear message and exit 2: the executable itself ran.
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert "mode" in proc.stderr


def test_colcon_loop_in_processes(colcon_install: tuple[str, Path],
                                  ros_env: dict[str, str]) -> None:
    """``ros2 run diesel_ros diesel-ros loop --processes`` from the colcon install."""
    kind, install = colcon_install
    if kind != "colcon":
        pytest.skip("one multi-process loop is enough: the symlink kind finds the same "
                    "executables (test_colcon_engine_runs)")
    proc = subprocess.run(_sourced(install, str(install / "lib/diesel_ros/diesel-ros"), "loop",
                                   "--processes", "--controller", "baseline"),
                          env=ros_env, capture_output=True, text=True, timeout=180)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-4000:]
    result = json.loads(proc.stdout[proc.stdout.index("{"):])
    assert result["samples"] == 161
