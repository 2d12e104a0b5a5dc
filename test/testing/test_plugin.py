"""The diesel_ros pytest plugin: cheap to load, loaded once, fixtures on an isolated domain."""

from __future__ import annotations

import ast
import os
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

import pytest
import rclpy
from rclpy.node import Node
from std_msgs.msg import Float64

from diesel_ros.nodes.qos import SAMPLE_QOS
from diesel_ros.ros_env import claim_domain_id

REPO = Path(__file__).resolve().parents[2]
#: Fixture names of test/conftest.py: the plugin's must never shadow them.
PROJECT_FIXTURES = {"ros_context", "executor", "spin", "ros_env", "engine_model_dir"}
PLUGIN_FIXTURES = {"diesel_domain_id", "diesel_context", "diesel_executor", "diesel_spin",
                   "diesel_env", "diesel_loop"}


def _user_env(*extra_path: Path) -> dict[str, str]:
    """A child that claims its own domain and imports this checkout's diesel_ros."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("ROS_DOMAIN_ID", "DIESEL_ROS_DOMAIN_LOCKED", "PYTEST_ADDOPTS")}
    env["PYTHONPATH"] = os.pathsep.join(str(p) for p in (*extra_path, REPO))
    return env


def _pytest(args: list[str], cwd: Path, env: dict[str, str]) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "pytest", "-p", "no:cacheprovider", *args],
                          cwd=cwd, env=env, capture_output=True, text=True, timeout=120)


def test_importing_the_plugin_loads_no_ros() -> None:
    """Loaded into every pytest run of whoever installs diesel_ros: it must stay light."""
    heavy = ("rclpy", "numpy", "std_msgs", "diesel_ros.system", "diesel_ros.engine",
             "diesel_ros.testing.harness")
    code = (f"import sys, diesel_ros.testing; print([m for m in {heavy!r} "
            "if m in sys.modules])")
    out = subprocess.run([sys.executable, "-c", code], env=_user_env(), capture_output=True,
                         text=True, check=True, timeout=60)
    assert out.stdout.strip() == "[]", out.stdout + out.stderr


def test_fixtures_are_prefixed_and_clash_with_none_of_ours(request: pytest.FixtureRequest) -> None:
    import diesel_ros.testing as plugin

    assert request.config.pluginmanager.is_registered(plugin)
    assert not PLUGIN_FIXTURES & PROJECT_FIXTURES
    assert set(plugin.__all__) >= PLUGIN_FIXTURES
    assert callable(plugin.run_against_engine) and plugin.LoopRun.__name__ == "LoopRun"


def test_context_is_isolated_on_a_locked_localhost_domain(
        diesel_context, diesel_domain_id, diesel_executor, diesel_spin, diesel_env) -> None:
    assert diesel_context.get_domain_id() == diesel_domain_id
    assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert diesel_env["ROS_DOMAIN_ID"] == str(diesel_domain_id)
    assert diesel_env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    # the domain is locked for this process: no other process can claim it
    lock = Path(tempfile.gettempdir()) / "diesel_ros_domains" / f"{diesel_domain_id}.lock"
    grab = ("import fcntl, sys; f = open(sys.argv[1], 'w'); "
            "fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)")
    assert subprocess.run([sys.executable, "-c", grab, str(lock)],
                          capture_output=True, timeout=30).returncode != 0
    # a publisher on the same domain is seen, one on another domain is not
    other_domain = claim_domain_id()
    assert other_domain != diesel_domain_id
    contexts = {}
    for name, domain in (("same", diesel_domain_id), ("other", other_domain)):
        contexts[name] = rclpy.Context()
        rclpy.init(context=contexts[name], domain_id=domain)
    try:
        publishers = [Node(f"talker_{n}", context=c) for n, c in contexts.items()]
        for node, name in zip(publishers, contexts, strict=True):
            node.create_publisher(Float64, f"/isolation/{name}", SAMPLE_QOS)
        listener = Node("listener", context=diesel_context)
        diesel_executor.add_node(listener)
        assert diesel_spin(diesel_executor,
                           lambda: listener.count_publishers("/isolation/same") == 1, 10.0)
        diesel_spin(diesel_executor, lambda: False, 1.0)
        assert listener.count_publishers("/isolation/other") == 0
    finally:
        for node in publishers:
            node.destroy_node()
        for context in contexts.values():
            rclpy.shutdown(context=context)


def _fake_distribution(site: Path, entry_name: str) -> None:
    """An installed distribution whose only content is diesel_ros's pytest11 entry point."""
    info = site / "diesel_ros_entry_point-0.0.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: diesel-ros-entry-point\n"
                                   "Version: 0.0\n")
    (info / "entry_points.txt").write_text(f"[pytest11]\n{entry_name} = diesel_ros.testing\n")


USER_TEST = textwrap.dedent('''
    def test_domain(diesel_context, diesel_domain_id):
        assert diesel_context.get_domain_id() == diesel_domain_id
''')


@pytest.mark.parametrize("how", [[], ["-p", "diesel_ros.testing"], ["conftest"]])
def test_entry_point_and_explicit_loading_do_not_clash(tmp_path: Path, how: list[str]) -> None:
    """With the entry point installed, ``-p diesel_ros.testing`` or ``pytest_plugins`` is a no-op.

    pytest registers a plugin once per name: the entry point's name must be the module's,
    ``diesel_ros.testing``, or pytest fails with "Plugin already registered under a
    different name" when a user also names the module.
    """
    _fake_distribution(tmp_path / "site", "diesel_ros.testing")
    repo = tmp_path / "user_repo"
    repo.mkdir()
    (repo / "test_user.py").write_text(USER_TEST)
    if how == ["conftest"]:
        (repo / "conftest.py").write_text('pytest_plugins = ["diesel_ros.testing"]\n')
        how = []
    result = _pytest([*how, "-q", "test_user.py"], repo, _user_env(tmp_path / "site"))
    assert result.returncode == 0, result.stdout + result.stderr
    assert "1 passed" in result.stdout


def test_setup_py_names_the_entry_point_after_the_module() -> None:
    """Once setup.py declares the plugin, it must be ``diesel_ros.testing = diesel_ros.testing``."""
    tree = ast.parse((REPO / "setup.py").read_text())
    strings = [n.value for n in ast.walk(tree) if isinstance(n, ast.Constant)
               and isinstance(n.value, str) and "diesel_ros.testing" in n.value]
    if not strings:
        pytest.skip("setup.py has no pytest11 entry point yet")
    for text in strings:
        assert text.replace(" ", "") == "diesel_ros.testing=diesel_ros.testing", text


def test_fixtures_listed_by_pytest(tmp_path: Path) -> None:
    result = _pytest(["-p", "diesel_ros.testing", "--fixtures"], tmp_path, _user_env())
    assert result.returncode in (0, 5), result.stdout + result.stderr
    assert "fixtures defined from diesel_ros.testing" in result.stdout, result.stdout
    listed = result.stdout.split("fixtures defined from diesel_ros.testing", 1)[1]
    listed = listed.split(" fixtures defined from ", 1)[0]
    names = {line.split()[0] for line in listed.splitlines()
             if line and not line.startswith((" ", "-", "="))}
    assert names == PLUGIN_FIXTURES, listed


def test_a_domain_someone_else_is_on_is_not_quiet(diesel_env) -> None:
    """own_domain_id skips a domain on which a system that takes no locks already runs."""
    from diesel_ros.testing.harness import _domain_is_quiet

    busy, free = claim_domain_id(), claim_domain_id()
    env = {**diesel_env, "ROS_DOMAIN_ID": str(busy)}
    code = ("import rclpy, sys; from rclpy.node import Node; rclpy.init(); "
            "n = Node('someone_else'); print('up', flush=True); rclpy.spin(n)")
    proc = subprocess.Popen([sys.executable, "-c", code], env=env, stdout=subprocess.PIPE,
                            text=True)
    try:
        assert proc.stdout.readline().strip() == "up"
        assert not _domain_is_quiet(busy, wait=5.0)
        assert _domain_is_quiet(free, wait=0.5)
    finally:
        proc.kill()
        proc.wait(timeout=20)
