"""Test fixtures: an isolated ROS 2 context per test on a DDS domain of this process's own.

DDS is restricted to the local host, and each pytest process claims a free domain id
(an exclusive lock file per id), so parallel runs on one machine never cross-talk.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable, Iterator

import pytest

from diesel_ros.ros_env import claim_domain_id

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
os.environ.setdefault("AMENT_PREFIX_PATH", sys.prefix)
# Each pytest process runs on a domain of its own: the one the Makefile's wrapper locked
# for it, or else one it locks now, whatever ROS_DOMAIN_ID the caller had.
_locked = os.environ.get("DIESEL_ROS_DOMAIN_LOCKED")
if _locked and _locked == os.environ.get("ROS_DOMAIN_ID"):
    DOMAIN_ID = int(_locked)
else:
    DOMAIN_ID = claim_domain_id()
os.environ["ROS_DOMAIN_ID"] = str(DOMAIN_ID)


@pytest.fixture
def ros_context() -> Iterator[object]:
    """A fresh rclpy Context on this process's domain, shut down after the test."""
    import rclpy

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=DOMAIN_ID)
    try:
        yield context
    finally:
        if context.ok():
            rclpy.shutdown(context=context)


@pytest.fixture
def executor(ros_context: object) -> Iterator[object]:
    """A SingleThreadedExecutor on the test's context; its nodes are destroyed after."""
    from rclpy.executors import SingleThreadedExecutor

    ex = SingleThreadedExecutor(context=ros_context)
    try:
        yield ex
    finally:
        for node in list(ex.get_nodes()):
            ex.remove_node(node)
            node.destroy_node()
        ex.shutdown(timeout_sec=1.0)


def spin_until(executor: object, predicate: Callable[[], bool], timeout: float = 10.0) -> bool:
    """Spin ``executor`` until ``predicate()`` holds or ``timeout`` seconds pass."""
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            return False
        executor.spin_once(timeout_sec=0.01)
    return True


@pytest.fixture
def spin() -> Callable[..., bool]:
    """The :func:`spin_until` helper as a fixture."""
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
