"""The closed loop with one process per node: the installed executables, as ``ros2 run``.

For users who want the deployed topology without ros2 launch (``diesel-ros loop
--processes``): each node is started from ``<prefix>/lib/diesel_ros/NAME``, the prefix
being the package's in the ament index (:func:`diesel_ros.system.share.package_prefix`),
with the parameters of :func:`diesel_ros.system.loop.loop_parameters`, and a probe in
this process collects the samples until the last one.
"""

from __future__ import annotations

import os
import signal
import subprocess
import time
from dataclasses import replace

import numpy as np

from diesel_ros.system import share
from diesel_ros.system.launching import node_environment
from diesel_ros.system.loop import LoopSpec, loop_parameters
from diesel_ros.system.probe import Probe
from diesel_ros.system.session import LocalSession

__all__ = ["NodeProcessError", "executable", "ros_args", "run_processes"]


class NodeProcessError(RuntimeError):
    """A node process of the loop exited with an error."""


def executable(name: str) -> str:
    """Where ``ros2 run diesel_ros NAME`` finds the executable: the package's ament prefix.

    Wherever the package was installed (pip into a venv, ``colcon build``, ``colcon build
    --symlink-install``), not necessarily under this Python's ``sys.prefix``.
    """
    return str(share.executable(name))


def ros_args(params: dict[str, object]) -> list[str]:
    """``--ros-args -p key:=value ...`` for a node's parameters."""
    out = ["--ros-args"]
    for key, value in params.items():
        if isinstance(value, bool):
            text = str(value).lower()
        elif isinstance(value, list):
            text = "[" + ", ".join(f"'{v}'" for v in value) + "]"
        else:
            text = str(value)
        out += ["-p", f"{key}:={text or repr('')}"]  # '' is YAML's empty string
    return out


def run_processes(spec: LoopSpec, timeout: float = 60.0) -> dict[str, np.ndarray]:
    """Each node its own process; a probe here collects the samples until the last one."""
    params = loop_parameters(replace(spec, observers=spec.observers + 1, start_delay=1.0))
    env = node_environment(params)
    engine = params.pop("engine")
    commands = [([executable(name), *ros_args(p)], name) for name, p in params.items()]
    procs: list[subprocess.Popen[bytes]] = []
    try:
        with LocalSession() as session:
            probe = session.add(Probe)
            for cmd, name in commands:
                procs.append(subprocess.Popen(cmd, env={**os.environ, **env.get(name, {})}))
            time.sleep(1.0)  # let the subscribers come up before the engine counts them
            procs.append(subprocess.Popen([executable("engine"), *ros_args(engine)]))
            session.spin_until(lambda: probe.samples_seen(spec.sample_time) >= spec.n_samples
                               or any(p.poll() not in (None, 0) for p in procs),
                               timeout=timeout, what="multi-process loop")
            failed = [p.args[0] for p in procs if p.poll() not in (None, 0)]
            if failed:
                raise NodeProcessError(f"node process(es) failed: {failed}")
            return probe.signals()
    finally:
        _stop(procs)


def _stop(procs: list[subprocess.Popen[bytes]]) -> None:
    for p in reversed(procs):
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
    for p in procs:
        try:
            p.wait(timeout=15)
        except subprocess.TimeoutExpired:
            p.kill()
