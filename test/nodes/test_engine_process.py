"""The installed ``engine`` executable as a separate process, driven from the test."""

from __future__ import annotations

import signal
import subprocess

import pytest
from rclpy.node import Node
from std_msgs.msg import Float64

from diesel_ros import topics
from diesel_ros.engine import EngineConfig, VirtualEngine
from diesel_ros.nodes.gate import SampleGate
from diesel_ros.nodes.qos import SAMPLE_QOS
from diesel_ros.system.share import executable


def _engine_exe() -> str:
    """The installed engine wherever the package is (pip, colcon): its ament prefix."""
    return str(executable("engine"))


@pytest.mark.parametrize("engine_executor", ["single", "events"])
def test_engine_subprocess_lockstep(
    executor, spin, ros_context, ros_env, engine_executor: str
) -> None:
    """Same samples as the core on either executor, and a clean exit on SIGINT."""
    proc = subprocess.Popen(
        [_engine_exe(), "--ros-args", "-p", "mode:=lockstep",
         "-p", f"executor:={engine_executor}"],
        env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )
    try:
        node = Node("test_driver", context=ros_context)
        pub = node.create_publisher(Float64, topics.PUMP_POSITION, SAMPLE_QOS)
        samples: list[dict[str, float]] = []
        commands = [0.35] * 10 + [0.6] * 10

        def on_sample(values: dict[str, float], valid: bool) -> None:
            samples.append(values)
            if len(samples) <= len(commands):
                pub.publish(Float64(data=commands[len(samples) - 1]))

        SampleGate(node, topics.ENGINE_OUTPUTS, on_sample)
        executor.add_node(node)
        assert spin(executor, lambda: len(samples) > len(commands) or proc.poll() is not None,
                    timeout=30.0) and proc.poll() is None, (
            f"got {len(samples)} samples; engine exit {proc.poll()}")
        core = VirtualEngine(EngineConfig())
        expected = [core.reset()] + [core.step(t) for t in commands]
        assert [s[topics.SPEED] for s in samples] == [e.speed for e in expected]
    finally:
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=15)
    assert proc.returncode == 0, out
