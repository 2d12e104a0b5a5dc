"""The closed loop with one process per node: the installed executables, as ``ros2 run``.

For users who want the deployed topology without ros2 launch (``diesel-ros loop
--processes``): each node is started from ``<prefix>/lib/diesel_ros/NAME``, the prefix
being the package's in the ament index (:func:`diesel_ros.system.share.package_prefix`),
with the parameters of :func:`diesel_ros.system.loop.loop_parameters`, and a probe in
this process collects the samples until the last one.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from diesel_ros.system import share
from diesel_ros.system.launching import node_environment
from diesel_ros.system.loop import LoopSpec, loop_parameters
from diesel_ros.system.probe import Probe
from diesel_ros.system.session import LocalSession, SessionTimeoutError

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
            _wait_for_the_loop(session, probe, procs, spec, timeout)
            failed = [p.args[0] for p in procs if p.poll() not in (None, 0)]
            if failed:
                raise NodeProcessError(f"node process(es) failed: {failed}")
            return probe.signals()
    finally:
        _stop(procs)


def _cpu_seconds(procs: list[subprocess.Popen[bytes]]) -> list[float]:
    """CPU seconds each node process has used so far (0 where /proc is not there)."""
    tick = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100
    out = []
    for p in procs:
        try:
            fields = Path(f"/proc/{p.pid}/stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            out.append(0.0)
            continue
        out.append((int(fields[11]) + int(fields[12])) / tick)  # utime, stime
    return out


#: A node using this share of a core or more is working (an idle node, spinning with
#: nothing to do, uses well under 1 %): a controller compiling its kernels is progress.
_BUSY_SHARE = 0.1


def _wait_for_the_loop(session: LocalSession, probe: Probe,
                       procs: list[subprocess.Popen[bytes]], spec: LoopSpec,
                       timeout: float) -> None:
    """Spin until the last sample, a node fails, or nothing moves for ``timeout`` s.

    Progress is a new sample, or a node process busy on the CPU: a controller compiling
    its kernels into a cold numba cache (its first sample after ``colcon build``) can
    take minutes of a loaded machine's wall time, while a loop that is stuck (no DDS
    match, a lost answer) has every node idle. So the loop is given up only when it has
    stood still for ``timeout`` s, however slow the machine.
    """
    def finished() -> bool:
        return (probe.samples_seen(spec.sample_time) >= spec.n_samples
                or any(p.poll() not in (None, 0) for p in procs))

    seen, cpu, at = -1, _cpu_seconds(procs), time.monotonic()
    still_since = at
    while not finished():
        with contextlib.suppress(SessionTimeoutError):
            session.spin_until(finished, timeout=1.0, what="multi-process loop")
        now, now_seen, now_cpu = time.monotonic(), probe.samples_seen(spec.sample_time), \
            _cpu_seconds(procs)
        busy = max((b - a for a, b in zip(cpu, now_cpu, strict=True)), default=0.0)
        if now_seen > seen or busy >= _BUSY_SHARE * (now - at):
            still_since = now
        elif now - still_since > timeout:
            raise SessionTimeoutError(f"multi-process loop: no progress for {timeout} s "
                                      f"({now_seen} of {spec.n_samples} samples)")
        seen, cpu, at = now_seen, now_cpu, now


def _stop(procs: list[subprocess.Popen[bytes]]) -> None:
    for p in reversed(procs):
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
    for p in procs:
        try:
            p.wait(timeout=15)
        except subprocess.TimeoutExpired:
            p.kill()
