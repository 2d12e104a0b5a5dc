"""Lockstep through DDS against a bare ping-pong, both across two processes.

The engine (or the echo) runs as a separate process, exactly as ``ros2 run`` starts it,
and this process drives it. The lockstep figure is engine samples per second; the
reference is ping-pong round trips per second; their ratio says how much of the DDS
round-trip budget one engine sample costs. Both are measured for every pairing of
executors (driver and answering side, each SingleThreadedExecutor or EventsExecutor),
and the ratio that counts compares the fastest of each (docs/BENCHMARKS.md: the reference is the
fastest configuration that works).
"""

from __future__ import annotations

import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager

from rclpy.node import Node
from std_msgs.msg import Float64

from diesel_ros import topics
from diesel_ros.benchmarks.child import child
from diesel_ros.nodes.gate import SampleGate
from diesel_ros.nodes.qos import SAMPLE_QOS
from diesel_ros.nodes.runtime import EXECUTORS
from diesel_ros.system.session import LocalSession
from diesel_ros.system.share import executable


@contextmanager
def _partner(cmd: list[str], executor: str = "single") -> Iterator[LocalSession]:
    """Start ``cmd`` as the other process; yield a session for this side; stop both."""
    with child(cmd, wait_s=10.0, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL), \
            LocalSession(executor) as session:
        yield session


def ping_pong(n: int = 3000, executor: str = "single", echo_executor: str = "single") -> float:
    """Round trips per second to a bare echo node in another process."""
    cmd = [sys.executable, "-m", "diesel_ros.nodes.echo",
           "--ros-args", "-p", f"executor:={echo_executor}"]
    with _partner(cmd, executor) as session:
        node = session.add(lambda **kw: Node("bench_ping", **kw))
        got = [0]
        pub = node.create_publisher(Float64, "/bench/ping", SAMPLE_QOS)
        node.create_subscription(Float64, "/bench/pong",
                                 lambda _m: got.__setitem__(0, got[0] + 1), SAMPLE_QOS)
        session.spin_until(lambda: pub.get_subscription_count() > 0 and
                           node.count_publishers("/bench/pong") > 0, 30, "echo discovery")
        while got[0] == 0:  # the first answer proves the echo's own subscription matched
            pub.publish(Float64(data=0.0))
            session.executor.spin_once(timeout_sec=0.2)
        start_count, t0 = got[0], time.perf_counter()
        for i in range(n):
            target = got[0] + 1
            pub.publish(Float64(data=float(i)))
            session.spin_until(lambda t=target: got[0] >= t, 10, "echo")
        return (got[0] - start_count) / (time.perf_counter() - t0)


def lockstep(n: int = 2000, executor: str = "single", engine_executor: str = "single") -> float:
    """Engine samples per second, engine in another process, driven one command a sample."""
    exe = executable("engine")
    cmd = [str(exe), "--ros-args", "-p", "mode:=lockstep", "-p", f"executor:={engine_executor}"]
    with _partner(cmd, executor) as session:
        node = session.add(lambda **kw: Node("bench_driver", **kw))
        pub = node.create_publisher(Float64, topics.PUMP_POSITION, SAMPLE_QOS)
        count = [0]

        def on_sample(_values: dict[str, float], _valid: bool) -> None:
            count[0] += 1
            pub.publish(Float64(data=0.3 + 0.4 * ((count[0] // 50) % 2)))

        SampleGate(node, topics.ENGINE_OUTPUTS, on_sample)
        session.spin_until(lambda: count[0] >= 20, 60, "engine start")
        start_count, t0 = count[0], time.perf_counter()
        session.spin_until(lambda: count[0] >= start_count + n, 120, "lockstep run")
        return (count[0] - start_count) / (time.perf_counter() - t0)


def run() -> dict[str, float]:
    """Both figures for every pairing of executors; the ratio uses the fastest of each.

    Keys are ``<driver>_<answering side>_...``. Each pairing measures the ping-pong before
    and after its lockstep run and takes the mean, so slow drifts of a shared machine
    hit both figures alike.
    """
    out: dict[str, float] = {}
    for driver in EXECUTORS:
        for answering in EXECUTORS:
            key = f"{driver}_{answering}"
            pp = ping_pong(executor=driver, echo_executor=answering)
            ls = lockstep(executor=driver, engine_executor=answering)
            pp = 0.5 * (pp + ping_pong(executor=driver, echo_executor=answering))
            out[f"{key}_ping_pong_round_trips_per_s"] = pp
            out[f"{key}_lockstep_samples_per_s"] = ls
            out[f"{key}_lockstep_over_ping_pong"] = ls / pp
    best_pp = max(v for k, v in out.items() if k.endswith("_ping_pong_round_trips_per_s"))
    best_ls = max(v for k, v in out.items() if k.endswith("_lockstep_samples_per_s"))
    out["best_ping_pong_round_trips_per_s"] = best_pp
    out["best_lockstep_samples_per_s"] = best_ls
    out["lockstep_over_ping_pong"] = best_ls / best_pp
    return out
