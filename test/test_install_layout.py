"""The installed layout that ``ros2 run diesel_ros NAME`` relies on, for each install kind.

ros2run finds ``<prefix>/lib/diesel_ros/NAME`` where ``<prefix>`` is the AMENT_PREFIX_PATH
entry holding the package marker; ``diesel-ros loop --processes`` starts the nodes from
the same place (:func:`diesel_ros.system.share.executable`). Three kinds of install lay
the prefix out differently, and :func:`check_install` checks what each one promises:

- ``pip`` (a wheel into a venv, as the Makefile does): the prefix is that Python's
  ``sys.prefix``, the console scripts are in ``<prefix>/bin`` and ``lib/diesel_ros/``
  holds shims that exec them;
- ``colcon`` (``colcon build``): an isolated prefix ``install/diesel_ros`` with the
  console scripts themselves in ``lib/diesel_ros/`` and a copy of the package in its
  site-packages;
- ``colcon-symlink`` (``colcon build --symlink-install``): the same prefix, but the data
  files link back to the workspace and the package is imported from the sources.

The tests here check the install this test run sees (the Makefile's pip install, or the
colcon install under ``colcon test``); test_colcon_layout.py builds both colcon kinds.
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
#: Everything ``ros2 run diesel_ros NAME`` can start: the nodes and the command line.
RUNNABLE = (*EXECUTABLES, "diesel-ros")


def _prefix() -> Path:
    from ament_index_python.packages import get_package_prefix

    return Path(get_package_prefix("diesel_ros"))


def install_kind(prefix: Path) -> str:
    """``pip``, ``colcon`` or ``colcon-symlink``: who laid out ``prefix``."""
    if not (prefix / "share/colcon-core/packages/diesel_ros").is_file():
        return "pip"
    return "colcon-symlink" if (prefix / "share/diesel_ros/package.xml").is_symlink() \
        else "colcon"


def _site_packages(prefix: Path) -> Path:
    found = sorted((prefix / "lib").glob("python3*/site-packages"))
    assert found, f"no site-packages under {prefix}/lib"
    return found[0]


def check_install(prefix: Path, python_prefix: Path | None = None) -> str:
    """Assert what the install at ``prefix`` promises for its kind; return the kind.

    ``python_prefix`` is the ``sys.prefix`` of the Python a pip install went into.
    """
    kind = install_kind(prefix)
    assert (prefix / "share/ament_index/resource_index/packages/diesel_ros").is_file()
    manifest = (prefix / "share/diesel_ros/package.xml").read_text()
    assert "<build_type>ament_python</build_type>" in manifest
    share = prefix / "share/diesel_ros"
    assert (share / "models/default/model.json").is_file()
    assert (share / "launch/closed_loop.launch.py").is_file()
    assert (share / "config/engine.yaml").is_file()
    for name in RUNNABLE:
        exe = prefix / "lib" / "diesel_ros" / name
        assert exe.is_file() and os.access(exe, os.X_OK), exe
        text = exe.read_text()
        if kind == "pip":  # a shim that execs the console script of the same prefix
            assert text.startswith("#!/bin/sh") and f"/bin/{name}" in text, exe
            assert os.access(prefix / "bin" / name, os.X_OK), prefix / "bin" / name
        else:  # colcon: the console script itself, on a Python interpreter
            head = text.splitlines()[0]
            assert head.startswith("#!") and "python" in head, f"{exe}: {head}"
    if kind == "pip":
        assert python_prefix is None or prefix == python_prefix, (prefix, python_prefix)
    site = _site_packages(prefix)
    if kind in ("pip", "colcon"):  # a copy of the package in the prefix's site-packages
        assert (site / "diesel_ros/system/share.py").is_file()
        assert not (site / "diesel_ros").is_symlink()
    if kind == "colcon-symlink":
        assert (share / "config/engine.yaml").is_symlink()
        link = next(site.glob("*.egg-link"), None) or next(site.glob("__editable__*"), None)
        assert link is not None, f"no development link in {site}"
    return kind


def test_the_installed_prefix_keeps_its_promises() -> None:
    """The prefix the ament index gives holds what this kind of install promises."""
    check_install(_prefix(), python_prefix=Path(sys.prefix))


def test_processes_start_the_nodes_of_the_ament_prefix() -> None:
    """``diesel-ros loop --processes`` runs what ``ros2 run`` would, from the same prefix."""
    from diesel_ros.system.processes import executable

    for name in EXECUTABLES:
        assert Path(executable(name)) == _prefix() / "lib" / "diesel_ros" / name


def test_a_missing_executable_is_named(monkeypatch: pytest.MonkeyPatch,
                                       tmp_path: Path) -> None:
    from diesel_ros.system import share

    monkeypatch.setattr(share, "package_prefix", lambda: tmp_path)
    with pytest.raises(FileNotFoundError, match=f"no executable 'engine' in {tmp_path}"):
        share.executable("engine")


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
