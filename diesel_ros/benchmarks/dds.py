"""Lockstep through DDS against a bare ping-pong, both across two processes.

The engine (or the echo) runs as a separate process, exactly as ``ros2 run`` starts it;
this process drives it with a SingleThreadedExecutor. The lockstep figure is engine
samples per second; the reference is ping-pong round trips per second; their ratio says
how much of the DDS round trip budget one engine sample costs.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from std_msgs.msg import Float64

from diesel_ros import topics
from diesel_ros.nodes import _common as c


def _start(cmd: list[str]) -> subprocess.Popen[str]:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            text=True)


def _stop(proc: subprocess.Popen[str]) -> None:
    proc.send_signal(signal.SIGINT)
    try:
        proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()


def _spin_until(ex: SingleThreadedExecutor, done, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while not done():
        ex.spin_once(timeout_sec=0.01)
        if time.monotonic() > deadline:
            raise TimeoutError("benchmark partner did not answer")


def ping_pong(context: rclpy.Context, n: int = 3000) -> float:
    """Round trips per second to a bare echo node in another process."""
    proc = _start([sys.executable, "-m", "diesel_ros.benchmarks.echo"])
    node = Node("bench_ping", context=context)
    ex = SingleThreadedExecutor(context=context)
    ex.add_node(node)
    got = [0]
    pub = node.create_publisher(Float64, "/bench/ping", c.SAMPLE_QOS)
    node.create_subscription(Float64, "/bench/pong", lambda _m: got.__setitem__(0, got[0] + 1),
                             c.SAMPLE_QOS)
    try:
        _spin_until(ex, lambda: pub.get_subscription_count() > 0 and
                    node.count_publishers("/bench/pong") > 0, 30)
        # First answer proves the echo's subscription matched too.
        while got[0] == 0:
            pub.publish(Float64(data=0.0))
            ex.spin_once(timeout_sec=0.2)
        start_count, t0 = got[0], time.perf_counter()
        for i in range(n):
            target = got[0] + 1
            pub.publish(Float64(data=float(i)))
            _spin_until(ex, lambda t=target: got[0] >= t, 10)
        rate = (got[0] - start_count) / (time.perf_counter() - t0)
    finally:
        ex.remove_node(node)
        node.destroy_node()
        _stop(proc)
    return rate


def lockstep(context: rclpy.Context, n: int = 2000) -> float:
    """Engine samples per second, engine in another process, driven one command a sample."""
    exe = Path(sys.prefix) / "lib" / "diesel_ros" / "engine"
    proc = _start([str(exe), "--ros-args", "-p", "mode:=lockstep"])
    node = Node("bench_driver", context=context)
    ex = SingleThreadedExecutor(context=context)
    ex.add_node(node)
    pub = node.create_publisher(Float64, topics.PUMP_POSITION, c.SAMPLE_QOS)
    count = [0]

    def on_sample(_values: dict[str, float], _valid: bool) -> None:
        count[0] += 1
        pub.publish(Float64(data=0.3 + 0.4 * ((count[0] // 50) % 2)))

    c.SampleGate(node, topics.ENGINE_OUTPUTS, on_sample)
    try:
        _spin_until(ex, lambda: count[0] >= 20, 60)
        start_count, t0 = count[0], time.perf_counter()
        _spin_until(ex, lambda: count[0] >= start_count + n, 120)
        rate = (count[0] - start_count) / (time.perf_counter() - t0)
    finally:
        ex.remove_node(node)
        node.destroy_node()
        _stop(proc)
    return rate


def run() -> dict[str, float]:
    """Both figures and their ratio, measured back to back on one context."""
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=int(os.environ.get("ROS_DOMAIN_ID", "0")))
    try:
        pp = ping_pong(context)
        ls = lockstep(context)
        pp2 = ping_pong(context)
    finally:
        rclpy.shutdown(context=context)
    ref = 0.5 * (pp + pp2)
    return {"ping_pong_round_trips_per_s": ref, "lockstep_samples_per_s": ls,
            "lockstep_over_ping_pong": ls / ref}
