"""Start-up: each executable to its "started" line, beside a bare rclpy node; the launch.

A node's start-up is the interpreter, its imports, the node's construction and its first
log line; a bare rclpy node (the interpreter, rclpy, one node, one log line) is the
floor every ROS 2 Python node pays, so each executable is measured beside it in the same
run. The launch figure is what a user waits for: from ``ros2 launch diesel_ros
closed_loop.launch.py`` to the engine's sample 0 and to the controller's answer (the
realtime loop running), beside ``ros2 launch`` of one bare rclpy node in the same run.
It needs a ``ros2`` command: on PATH (a ROS 2 install) or ``$DIESEL_ROS_ROS2`` (``make
bench ROS2CLI_VENV=...``, a venv with ros2cli and this package installed).
"""

from __future__ import annotations

import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from diesel_ros.benchmarks.child import child
from diesel_ros.system.share import executable, share_directory

#: The floor: what any rclpy node costs before its own code runs.
BARE_NODE = ("import rclpy, rclpy.node; rclpy.init(); n = rclpy.node.Node('bare'); "
             "n.get_logger().info('bare started'); rclpy.shutdown()")
NODES = ("engine", "reference", "baseline", "controller", "nmpc", "recorder")


def _until_line(cmd: list[str], marker: str, timeout: float = 60.0) -> float:
    """Seconds from spawning ``cmd`` to its first output line holding ``marker``."""
    t0 = time.perf_counter()
    with child(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True) as proc:
        assert proc.stdout is not None
        deadline = t0 + timeout
        for line in proc.stdout:
            if marker in line:
                return time.perf_counter() - t0
            if time.perf_counter() > deadline:
                break
        raise RuntimeError(f"{cmd[0]} printed no {marker!r} within {timeout:g} s")


def _node_args(name: str, tmp: Path) -> list[str]:
    config = share_directory() / "config"
    args = ["--ros-args"]
    if (config / f"{name}.yaml").is_file():
        args += ["--params-file", str(config / f"{name}.yaml")]
    if name == "recorder":
        args += ["-p", f"output:={tmp / 'bag'}"]
    return args


def node_startups(repeats: int = 3) -> dict[str, Any]:
    """Median seconds to "started" of each executable and of a bare rclpy node."""
    out: dict[str, Any] = {}
    bare = [_until_line([sys.executable, "-c", BARE_NODE], "bare started")
            for _ in range(repeats)]
    out["bare_rclpy_node_s"] = statistics.median(bare)
    for name in NODES:
        times = []
        for _ in range(repeats):
            with tempfile.TemporaryDirectory() as tmp:
                times.append(_until_line([str(executable(name)), *_node_args(name, Path(tmp))],
                                         "started"))
        out[f"{name}_s"] = statistics.median(times)
        out[f"{name}_over_bare"] = out[f"{name}_s"] / out["bare_rclpy_node_s"]
    return out


#: The launch's floor: ``ros2 launch`` of one bare rclpy node that publishes at 20 Hz.
BARE_LAUNCH = """
import sys
from launch import LaunchDescription
from launch.actions import ExecuteProcess

CODE = (
    "import rclpy, rclpy.node; from std_msgs.msg import Float64; rclpy.init(); "
    "n = rclpy.node.Node('bare'); p = n.create_publisher(Float64, '/bench/bare', 10); "
    "n.create_timer(0.05, lambda: p.publish(Float64(data=1.0))); rclpy.spin(n)")


def generate_launch_description():
    return LaunchDescription([ExecuteProcess(cmd=[sys.executable, '-c', CODE], output='log')])
"""


def ros2_command() -> str | None:
    """The ``ros2`` command to measure: ``$DIESEL_ROS_ROS2`` if set, else the one on PATH.

    ``make bench ROS2CLI_VENV=...`` sets it to a ros2cli venv's ``bin/ros2`` (the dev venv
    has no ros2cli: it is not on PyPI).
    """
    return os.environ.get("DIESEL_ROS_ROS2") or shutil.which("ros2")


def _ros2_env(ros2: str) -> dict[str, str]:
    """The environment of ``ros2 launch``: its own prefix first on AMENT_PREFIX_PATH.

    A ros2cli venv (or /opt/ros/DISTRO) is the prefix the package was installed into,
    which need not be this Python's (the dev venv runs the probe).
    """
    prefix = str(Path(ros2).resolve().parent.parent)
    env = dict(os.environ)
    rest = [p for p in env.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p and p != prefix]
    env["AMENT_PREFIX_PATH"] = os.pathsep.join([prefix, *rest])
    env["PATH"] = os.pathsep.join([str(Path(ros2).parent), env.get("PATH", "")])
    env.pop("PYTHONPATH", None)
    return env


def _session_cpu_s(sid: int) -> float | None:
    """CPU seconds (user + system) of every live process of session ``sid`` (Linux /proc).

    The launch and its nodes, counted when the loop runs: what this package's start-up
    costs whatever the load, where the wall time is the CPU share the machine gives.
    None where /proc is not there.
    """
    proc = Path("/proc")
    if not (proc / "self" / "stat").is_file():
        return None
    tick = os.sysconf("SC_CLK_TCK")
    total = 0
    for stat in proc.glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:  # ended meanwhile
            continue
        if int(fields[3]) == sid:  # fields after the name: state ppid pgrp session ...
            total += int(fields[11]) + int(fields[12])  # utime, stime
    return total / tick


def _launch_until(ros2: str, args: list[str], wanted: tuple[str, ...],
                  timeout: float) -> dict[str, Any]:
    """Seconds from ``ros2 launch ARGS`` to the first message on each topic of ``wanted``.

    Every topic is std_msgs/Float64. The probe subscribes before the launch starts; a
    probe on a topic the engine counts (``/engine/speed``, ``/clock``) would let the engine
    start before the launch's own nodes are there, so ``wanted`` must avoid them. The
    launch runs in a scratch directory (a recorder writes its bag there) and is stopped
    with SIGINT as Ctrl-C would.
    """
    from rclpy.node import Node
    from std_msgs.msg import Float64

    from diesel_ros.nodes.qos import SAMPLE_QOS
    from diesel_ros.system.session import LocalSession

    seen: dict[str, float] = {}
    with LocalSession() as session:
        node = session.add(lambda **kw: Node("bench_start", **kw))
        for topic in wanted:
            node.create_subscription(
                Float64, topic, lambda _m, t=topic: seen.setdefault(t, time.perf_counter()),
                SAMPLE_QOS)
        with tempfile.TemporaryDirectory() as scratch:
            (Path(scratch) / "bare.launch.py").write_text(BARE_LAUNCH)
            log = Path(scratch) / "launch.log"
            t0 = time.perf_counter()
            with log.open("w") as sink, child(
                    [ros2, "launch", *args], group=True, wait_s=20.0, env=_ros2_env(ros2),
                    stdout=sink, stderr=subprocess.STDOUT, cwd=scratch) as proc:
                session.spin_until(lambda: len(seen) == len(wanted) or proc.poll() is not None,
                                   timeout, f"the first messages of ros2 launch {args[-1]}")
                cpu = _session_cpu_s(proc.pid)
            said = log.read_text()[-1500:]
    if len(seen) < len(wanted):
        return {"error": f"ros2 launch {' '.join(args)} exited {proc.returncode} before "
                         f"{sorted(set(wanted) - set(seen))}", "launch_output": said}
    return {"cpu_s": cpu, **{topic: at - t0 for topic, at in seen.items()}}


def launch_first_sample(timeout: float = 60.0) -> dict[str, Any]:
    """Seconds from ``ros2 launch diesel_ros closed_loop.launch.py`` to its first samples.

    ``first_sample_s``: sample 0 on ``/engine/opacity`` (sent once every node is matched;
    the controller's answer if that comes first, the probe having matched late);
    ``loop_running_s``: the controller's first pump command, its answer to sample 0, from
    which the engine's realtime clock runs. Beside them, in the same call:
    ``bare_launch_s``, ``ros2 launch`` of one bare rclpy node to its first message (what
    any launch of a Python node costs), and ``ros2_floor_s``, ``ros2 launch ...
    --show-args`` (the ros2 command and this launch file, no node started). ``cpu_s`` and
    ``bare_launch_cpu_s``: CPU seconds of each launch and its processes until then, the
    part that does not depend on the load.
    """
    from diesel_ros import topics

    ros2 = ros2_command()
    if ros2 is None:
        return {"skipped": "no ros2 command: put one on PATH (a ROS 2 install) or run "
                           "make bench ROS2CLI_VENV=<a venv with ros2cli> (DIESEL_ROS_ROS2)"}
    loop = _launch_until(ros2, ["diesel_ros", "closed_loop.launch.py"],
                         (topics.OPACITY, topics.PUMP_POSITION), timeout)
    if "error" in loop:
        return loop
    bare = _launch_until(ros2, ["bare.launch.py"], ("/bench/bare",), timeout)
    if "error" in bare:
        return bare
    t1 = time.perf_counter()
    subprocess.run([ros2, "launch", "diesel_ros", "closed_loop.launch.py", "--show-args"],
                   env=_ros2_env(ros2), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                   check=True, timeout=60)
    # A probe matched after sample 0 sees sample 1 first: the answer to sample 0 bounds it.
    first = min(loop[topics.OPACITY], loop[topics.PUMP_POSITION])
    return {"first_sample_s": first, "loop_running_s": loop[topics.PUMP_POSITION],
            "bare_launch_s": bare["/bench/bare"], "ros2_floor_s": time.perf_counter() - t1,
            "cpu_s": loop["cpu_s"], "bare_launch_cpu_s": bare["cpu_s"],
            "ros2": ros2}


def run(repeats: int = 3) -> dict[str, Any]:
    """Node start-ups beside a bare rclpy node, the launch's first samples, the load.

    The launch is measured ``repeats`` times too; its median (and worst) are reported.
    """
    load = os.getloadavg()[0]
    out: dict[str, Any] = node_startups(repeats)
    launches = [launch_first_sample() for _ in range(repeats)]
    good = [r for r in launches if "loop_running_s" in r]
    if not good:
        out["launch"] = launches[0]
    else:
        for key in ("first_sample_s", "loop_running_s", "bare_launch_s", "ros2_floor_s",
                    "cpu_s", "bare_launch_cpu_s"):
            values = [r[key] for r in good if r[key] is not None]
            if not values:
                continue
            out[f"launch_{key}"] = statistics.median(values)
            out[f"launch_{key}_worst"] = max(values)
        out["launch_loop_running_over_bare_launch"] = (out["launch_loop_running_s"]
                                                       / out["launch_bare_launch_s"])
        out["launch_failed_runs"] = len(launches) - len(good)
    return {**out, "load_average_1min": load, "load_average_1min_after": os.getloadavg()[0],
            "cpus": os.cpu_count()}


if __name__ == "__main__":  # python -m diesel_ros.benchmarks.startup: this section alone
    import json

    print(json.dumps(run(), indent=2))
