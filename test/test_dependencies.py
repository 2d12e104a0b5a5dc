"""package.xml (rosdep keys) and setup.py (pip requirements) name the same dependencies.

``rosdep install`` reads package.xml and ``pip install .`` reads setup.py; when one list
gains a dependency the other must too, or one of the two installs starts nodes that fail
on an import. The table below maps each pip requirement to its rosdep key in rosdistro's
rosdep/python.yaml (checked with rosdep against the kilted distribution; no network
here), or to ``None`` when rosdistro has no key for it, in which case the README's
install section must give the pip command for it.
"""

from __future__ import annotations

import ast
import importlib.metadata
import re
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

#: pip distribution name -> rosdep key (None: no key in rosdistro, a pip install).
ROSDEP_KEYS: dict[str, str | None] = {
    "numpy": "python3-numpy",
    "scipy": "python3-scipy",
    "numba": "python3-numba",
    "matplotlib": "python3-matplotlib",
    "pyyaml": "python3-yaml",
    "casadi": "casadi-pip",
    "mcap-ros2-support": "mcap-ros2-support",
    "rosbags": "python3-rosbags-pip",
    "safetensors": None,
    "mcap": None,
    "zstandard": None,
    "lz4": None,
    "threadpoolctl": None,
    "tqdm": "python3-tqdm",
}
#: Keys of package.xml that are ROS packages (resolved from the distribution file, not a
#: pip requirement of setup.py: the ``[ros]`` extra or the ROS install provides them).
ROS_PACKAGES = {"rclpy", "rcl_interfaces", "std_msgs", "rosgraph_msgs", "ament_index_python",
                "launch", "launch_ros"}
#: Test-only keys, against setup.py's ``test`` extra.
TEST_KEYS = {"pytest": "python3-pytest", "pytest-timeout": "python3-pytest-timeout",
             "hypothesis": "python3-hypothesis"}


def _name(requirement: str) -> str:
    """The normalised distribution name of a requirement string (PEP 503)."""
    match = re.match(r"[A-Za-z0-9._-]+", requirement)
    assert match, requirement
    return re.sub(r"[-_.]+", "-", match.group(0)).lower()


def _setup_literal(name: str) -> object:
    """A literal bound in setup.py (module level or a ``setup()`` keyword), unexecuted."""
    tree = ast.parse((ROOT / "setup.py").read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign) and any(
                isinstance(t, ast.Name) and t.id == name for t in node.targets):
            return ast.literal_eval(node.value)
        if isinstance(node, ast.keyword) and node.arg == name:
            return ast.literal_eval(node.value)
    raise AssertionError(f"setup.py binds no literal {name}")


def _install_requires() -> set[str]:
    requires = _setup_literal("INSTALL_REQUIRES")
    assert isinstance(requires, list)
    return {_name(r) for r in requires}


def _package_xml(tag: str) -> set[str]:
    root = ET.parse(ROOT / "package.xml").getroot()
    return {(e.text or "").strip() for e in root.iter(tag)}


def test_every_requirement_has_a_row() -> None:
    unknown = _install_requires() - set(ROSDEP_KEYS)
    assert not unknown, f"setup.py requires {unknown}: add their rosdep key (or None) here"
    stale = set(ROSDEP_KEYS) - _install_requires()
    assert not stale, f"rows for {stale}, which setup.py no longer requires"


def test_package_xml_names_exactly_the_keyed_requirements() -> None:
    keys = _package_xml("exec_depend") - ROS_PACKAGES
    wanted = {k for k in ROSDEP_KEYS.values() if k is not None}
    assert keys == wanted, (f"package.xml lacks {sorted(wanted - keys)}, "
                            f"has unmapped {sorted(keys - wanted)}")
    assert _package_xml("exec_depend") >= ROS_PACKAGES


def test_test_depends_follow_the_test_extra() -> None:
    extras = _setup_literal("extras_require")
    assert isinstance(extras, dict)
    assert {_name(r) for r in extras["test"]} == set(TEST_KEYS)
    assert _package_xml("test_depend") == set(TEST_KEYS.values())


def test_readme_gives_the_pip_command_for_keyless_dependencies() -> None:
    """Each requirement without a rosdep key is on the README's ``pip install`` line."""
    keyless = {name for name, key in ROSDEP_KEYS.items() if key is None}
    lines = [line for line in (ROOT / "README.md").read_text().splitlines()
             if "pip install" in line and "rosdep" not in line]
    listed = {_name(word) for line in lines for word in line.split()
              if re.match(r"[A-Za-z0-9]", word)}
    assert keyless <= listed, f"README gives no pip install for {keyless - listed}"


def test_dask_is_only_in_the_cluster_extra() -> None:
    assert not {"dask", "distributed"} & _install_requires()
    extras = _setup_literal("extras_require")
    assert isinstance(extras, dict)
    assert {_name(r) for r in extras["cluster"]} == {"dask", "distributed"}


def test_installed_metadata_makes_dask_optional() -> None:
    """What ``pip install .`` resolves: dask only behind ``extra == "cluster"``."""
    try:
        requires = importlib.metadata.requires("diesel_ros") or []
    except importlib.metadata.PackageNotFoundError:
        pytest.skip("diesel_ros is not installed (make install)")
    for req in requires:
        if _name(req) in ("dask", "distributed"):
            assert 'extra == "cluster"' in req, req


def test_scheduler_without_the_extra_names_it(monkeypatch: pytest.MonkeyPatch,
                                              tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    from diesel_ros.cli import main
    from diesel_ros.system.share import default_model

    monkeypatch.setitem(sys.modules, "distributed", None)  # not installed
    code = main(["compare", "--model", str(default_model()), "--out", str(tmp_path / "o"),
                 "--scheduler", "tcp://127.0.0.1:1"])
    err = capsys.readouterr().err
    assert code == 2, err
    assert "pip install 'diesel_ros[cluster]'" in err and "distributed" in err, err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert not (tmp_path / "o").exists()
