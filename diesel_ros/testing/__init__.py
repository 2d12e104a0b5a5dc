"""pytest plugin: test your own ROS 2 node against the diesel_ros engine, in lockstep.

Installing diesel_ros registers this module as a pytest plugin (entry point ``pytest11``),
so its fixtures are there in every test of yours with nothing to import. Without the
entry point (a source checkout), load it with ``pytest -p diesel_ros.testing`` or
``pytest_plugins = ["diesel_ros.testing"]`` in your top-level conftest.py. Importing it is
cheap: rclpy, numpy and the engine load only when a fixture or the helper runs.

A test of your controller node (see docs/examples/test_my_controller.py)::

    from my_package.my_controller import MyController

    def test_tracks_the_reference(diesel_loop):
        run = diesel_loop(MyController, 200)              # physics engine, Fig. 11 profile
        assert abs(run.speed[99] - run.speed_ref[99]) < 5  # rpm, end of the 1600 rpm plateau
        assert run.metrics["speed_rmse"] < 150

    def test_on_the_neural_plant(diesel_loop, my_model_dir):
        run = diesel_loop(MyController, 100, plant="neural", model=my_model_dir,
                          node_params={"kp": 0.001}, load_c=0.02)

Fixtures (prefixed ``diesel_`` so they never clash with a project's own ``ros_context``,
``executor``...):

``diesel_domain_id`` (session)
    The DDS domain of this test process: locked for the process, DDS on localhost only
    (see :func:`~diesel_ros.testing.harness.own_domain_id`).
``diesel_context``
    A fresh ``rclpy.Context`` initialised on that domain, shut down after the test: build
    your nodes on it (``MyNode(context=diesel_context)``) to unit-test them by hand.
``diesel_executor``
    A SingleThreadedExecutor on ``diesel_context``; the nodes added to it are destroyed
    after the test.
``diesel_spin``
    :func:`~diesel_ros.testing.harness.spin_until`: ``diesel_spin(executor, predicate,
    timeout=10.0) -> bool``.
``diesel_env``
    ``os.environ`` for a node you start as a subprocess: same domain, localhost only.
``diesel_loop``
    :func:`~diesel_ros.testing.harness.run_against_engine`: ``diesel_loop(node_factory,
    n_samples, plant="physics", model=None, profile=None, *, node_params=None,
    timeout=10.0, executor="single", **engine_params) -> LoopRun``. Each call runs its own
    session (engine, reference, your node, a recorder) on a context of its own.

Names importable from here: ``run_against_engine``, ``LoopRun``, ``LoopTimeoutError``,
``LockstepError``, ``spin_until``, ``own_domain_id``, ``pump_for_speed``, ``SIGNALS``.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from typing import TYPE_CHECKING, Any

import pytest

if TYPE_CHECKING:
    from diesel_ros.testing.harness import (
        SIGNALS,
        LockstepError,
        LoopRun,
        LoopTimeoutError,
        own_domain_id,
        pump_for_speed,
        run_against_engine,
        spin_until,
    )

__all__ = [
    "SIGNALS",
    "LockstepError",
    "LoopRun",
    "LoopTimeoutError",
    "diesel_context",
    "diesel_domain_id",
    "diesel_env",
    "diesel_executor",
    "diesel_loop",
    "diesel_spin",
    "own_domain_id",
    "pump_for_speed",
    "run_against_engine",
    "spin_until",
]

_LAZY = {"SIGNALS", "LockstepError", "LoopRun", "LoopTimeoutError", "own_domain_id",
         "pump_for_speed", "run_against_engine", "spin_until"}


def __getattr__(name: str) -> Any:
    """The harness's names, imported on first use (keeps rclpy out of pytest's start-up)."""
    if name in _LAZY:
        from diesel_ros.testing import harness

        return getattr(harness, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


@pytest.fixture(scope="session")
def diesel_domain_id() -> int:
    """The DDS domain of this test process (locked for the process; DDS on localhost)."""
    from diesel_ros.testing.harness import own_domain_id

    return own_domain_id()


@pytest.fixture
def diesel_context(diesel_domain_id: int) -> Iterator[Any]:
    """A fresh rclpy Context on this process's domain, shut down after the test."""
    import rclpy

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=diesel_domain_id)
    try:
        yield context
    finally:
        if context.ok():
            rclpy.shutdown(context=context)


@pytest.fixture
def diesel_executor(diesel_context: Any) -> Iterator[Any]:
    """A SingleThreadedExecutor on ``diesel_context``; its nodes are destroyed after the test."""
    from rclpy.executors import SingleThreadedExecutor

    executor = SingleThreadedExecutor(context=diesel_context)
    try:
        yield executor
    finally:
        for node in list(executor.get_nodes()):
            executor.remove_node(node)
            node.destroy_node()
        executor.shutdown(timeout_sec=1.0)


@pytest.fixture
def diesel_spin() -> Callable[..., bool]:
    """``spin_until(executor, predicate, timeout=10.0) -> bool``."""
    from diesel_ros.testing.harness import spin_until

    return spin_until


@pytest.fixture
def diesel_env(diesel_domain_id: int) -> dict[str, str]:
    """Environment for a node started as a subprocess: this domain, DDS on localhost only."""
    env = dict(os.environ)
    env.update(ROS_DOMAIN_ID=str(diesel_domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               PYTHONUNBUFFERED="1")
    env.pop("DIESEL_ROS_DOMAIN_LOCKED", None)
    return env


@pytest.fixture
def diesel_loop(diesel_domain_id: int) -> Callable[..., Any]:
    """``run_against_engine``: run your node in lockstep with the engine, get a ``LoopRun``."""
    from diesel_ros.testing.harness import run_against_engine

    return run_against_engine
