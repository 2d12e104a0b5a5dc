"""Start-up: each executable to its "started" line, beside a bare rclpy node; the launch.

A node's start-up is the interpreter, its imports, the node's construction and its first
log line; a bare rclpy node (the interpreter, rclpy, one node, one log line) is the
floor every ROS 2 Python node pays, so each executable is measured beside it in the same
run. The launch figure is what a user waits for: from ``ros2 launch diesel_ros
closed_loop.launch.py`` to the first engine sample seen on ``/engine/speed``, measured
only where the ``ros2`` command is on PATH (a ROS 2 install, or a venv with ros2cli).
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from diesel_ros.system.share import executable, share_directory

#: The floor: what any rclpy node costs before its own code runs.
BARE_NODE = ("import rclpy, rclpy.node; rclpy.init(); n = rclpy.node.Node('bare'); "
             "n.get_logger().info('bare started'); rclpy.shutdown()")
NODES = ("engine", "reference", "baseline", "controller", "nmpc", "recorder")


def _until_line(cmd: list[str], marker: str, timeout: float = 60.0,
                env: dict[str, str] | None = None) -> float:
    """Seconds from spawning ``cmd`` to its first output line holding ``marker``."""
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env=dict(env or os.environ, PYTHONUNBUFFERED="1"))
    try:
        assert proc.stdout is not None
        deadline = t0 + timeout
        for line in proc.stdout:
            if marker in line:
                return time.perf_counter() - t0
            if time.perf_counter() > deadline:
                break
        raise RuntimeError(f"{cmd[0]} printed no {marker!r} within {timeout:g} s")
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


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


def launch_first_sample(timeout: float = 60.0) -> dict[str, Any]:
    """Seconds from ``ros2 launch diesel_ros closed_loop.launch.py`` to its first samples.

    ``first_sample_s``: sample 0 on ``/engine/speed`` (sent once every node is matched);
    ``loop_running_s``: sample 1 on ``/clock`` (sim time Ts), the realtime clock running,
    which it does from the controller's first answer to sample 0. Beside them,
    ``ros2_floor_s``: ``ros2 launch ... --show-args``, what the ros2 command and the
    launch file cost before any node starts. The launch runs in a scratch directory (its
    recorder writes a bag there).
    """
    ros2 = shutil.which("ros2")
    if ros2 is None:
        return {"skipped": "no ros2 command on PATH (a ROS 2 install or a ros2cli venv)"}
    from rclpy.node import Node
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64

    from diesel_ros import topics
    from diesel_ros.nodes.qos import SAMPLE_QOS
    from diesel_ros.system.session import LocalSession

    first: list[float] = []
    running: list[float] = []

    def on_clock(msg: Clock) -> None:
        if not running and msg.clock.sec * 1_000_000_000 + msg.clock.nanosec > 0:
            running.append(time.perf_counter())

    with LocalSession() as session:
        node = session.add(lambda **kw: Node("bench_start", **kw))
        node.create_subscription(Float64, topics.SPEED,
                                 lambda _m: first or first.append(time.perf_counter()),
                                 SAMPLE_QOS)
        node.create_subscription(Clock, topics.CLOCK, on_clock, SAMPLE_QOS)
        scratch = tempfile.TemporaryDirectory()
        log = Path(scratch.name) / "launch.log"
        t0 = time.perf_counter()
        with log.open("w") as sink:
            proc = subprocess.Popen([ros2, "launch", "diesel_ros", "closed_loop.launch.py"],
                                    stdout=sink, stderr=subprocess.STDOUT,
                                    start_new_session=True, cwd=scratch.name)
        try:
            session.spin_until(lambda: bool(running) or proc.poll() is not None, timeout,
                               "the launch's first samples")
        finally:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGINT)
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
            said = log.read_text()[-1500:]
            scratch.cleanup()
    if not (first and running):
        return {"error": f"ros2 launch exited {proc.returncode} before its first samples",
                "launch_output": said}
    t1 = time.perf_counter()
    subprocess.run([ros2, "launch", "diesel_ros", "closed_loop.launch.py", "--show-args"],
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=True, timeout=60)
    return {"first_sample_s": first[0] - t0, "loop_running_s": running[0] - t0,
            "ros2_floor_s": time.perf_counter() - t1, "ros2": ros2}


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
        for key in ("first_sample_s", "loop_running_s", "ros2_floor_s"):
            values = [r[key] for r in good]
            out[f"launch_{key}"] = statistics.median(values)
            out[f"launch_{key}_worst"] = max(values)
        out["launch_failed_runs"] = len(launches) - len(good)
    return {**out, "load_average_1min": load, "load_average_1min_after": os.getloadavg()[0],
            "cpus": os.cpu_count()}
