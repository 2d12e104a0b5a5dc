"""Test fixtures: an isolated ROS 2 context per test on a DDS domain of this process's own.

DDS is restricted to the local host, and each pytest process claims a free domain id
(an exclusive lock file per id), so parallel runs on one machine never cross-talk.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable

import pytest

from diesel_ros.testing import own_domain_id, spin_until

# Our suite uses the fixtures we ship to users (diesel_ros.testing, loaded through its
# pytest11 entry point): one locked, localhost-only domain per test process, exported so
# that nodes started as subprocesses join it. The short names below are our own tests'.
DOMAIN_ID = own_domain_id()
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
os.environ.setdefault("AMENT_PREFIX_PATH", sys.prefix)
os.environ["ROS_DOMAIN_ID"] = str(DOMAIN_ID)


@pytest.fixture
def ros_context(diesel_context: object) -> object:
    """A fresh rclpy Context on this process's domain (the plugin's ``diesel_context``)."""
    return diesel_context


@pytest.fixture
def executor(diesel_executor: object) -> object:
    """A SingleThreadedExecutor on the test's context (the plugin's ``diesel_executor``)."""
    return diesel_executor


@pytest.fixture
def spin() -> Callable[..., bool]:
    """``spin(executor, predicate, timeout)``: the plugin's :func:`spin_until`."""
    return spin_until


@pytest.fixture
def ros_env() -> dict[str, str]:
    """Environment for a node started as a subprocess: same domain, localhost only."""
    env = dict(os.environ)
    env["PYTHONUNBUFFERED"] = "1"
    return env


@pytest.fixture(scope="session")
def engine_model_dir(tmp_path_factory: pytest.TempPathFactory) -> object:
    """A small neural engine model of the paper's structure (6), fitted on physics data.

    Two minutes of APRBS-excited, noise-free engine data and short LM runs: good enough
    for the nodes to run on (seconds to build), not a measure of identification quality.
    """
    import numpy as np

    from diesel_ros.engine import VirtualEngine
    from diesel_ros.identification import NNOE, DieselEngineModel, SubModel, save_model
    from diesel_ros.signals.excitation import aprbs

    engine = VirtualEngine()
    pump = aprbs(1500, 0.1, low=0.1, high=0.9, min_hold=0.5, max_hold=5.0, seed=11)
    rows = [engine.reset()] + [engine.step(t) for t in pump[:-1]]
    sig = {name: np.array([getattr(r, name) for r in rows]) for name in
           ("speed", "intake_pressure", "airflow", "opacity")}
    sig["pump_position"] = pump
    specs = [("speed", ("pump_position",), 2, [1], [1]),
             ("intake_pressure", ("speed",), 1, [1], [1]),
             ("airflow", ("speed", "intake_pressure"), 0, [1, 1], [0, 0]),
             ("opacity", ("pump_position", "speed", "airflow"), 1, [1, 1, 1], [4, 4, 4])]
    subs = []
    for name, inputs, na, nb, nk in specs:
        u = np.column_stack([sig[i] for i in inputs])
        net = NNOE(na=na, nb=nb, nk=nk, hidden=4, seed=0).fit(u, sig[name], max_iter=25)
        subs.append(SubModel(name, inputs, net))
    out = tmp_path_factory.mktemp("engine_model") / "model"
    save_model(DieselEngineModel(subs, sample_time=0.1), out)
    return out


@pytest.fixture(scope="session", autouse=True)
def compiled_controller_kernels() -> None:
    """Compile (or load) the neural controller's numba kernels once, before any test runs.

    They are compiled at a controller's first sample into numba's on-disk cache beside
    the sources; in a fresh checkout or a fresh ``colcon build`` that cache is cold, and
    the first controller of the session would spend some 20 s of CPU on its first
    sample, inside a test that waits seconds for an answer. Done here, once, every test
    meets the cache warm (nodes started as processes from the same sources too), on a
    loaded machine as on an idle one. With ``DIESEL_ROS_JIT=0`` it only runs a few numpy
    steps.
    """
    from diesel_ros.control import kernels_warm

    kernels_warm.warm()
