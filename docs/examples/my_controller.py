"""An example of the controller node a diesel_ros user writes: a PI speed governor.

It reads the engine speed R(k) on /engine/speed and the speed reference on
/reference/speed (R_ref(k+1), one sample ahead) and answers each engine sample with one
pump position T(k) in [0, 1] on /engine/pump_position: a PI law with conditional-
integration anti-windup (the integrator stops while the output is clamped and the error
pushes it further out).

Run it against the engine (three terminals, same ROS_DOMAIN_ID; see docs/ROS.md)::

    ros2 run diesel_ros engine --ros-args -p mode:=lockstep   # or the `engine` console script
    ros2 run diesel_ros reference
    python docs/examples/my_controller.py --ros-args -p kp:=0.0015 -p ti:=0.4

Lockstep: the engine waits for exactly one /engine/pump_position per sample and advances
one sample per command. A node that answered every /engine/speed message would answer
sample 0 twice when the engine re-sends it (it does, until the first command arrives),
and the engine would run one sample ahead of it. So this node answers a sample only once
*both* inputs of that sample are new (like diesel_ros's SampleGate): whatever order the
executor serves the two topics in, one answer per sample.

Uses only rclpy, std_msgs, the topic names of diesel_ros.topics and diesel_ros's QoS
profile (reliable, keep-last 100, volatile): with best effort a subscriber may miss samples
and a lockstep loop stalls.
"""

from __future__ import annotations

import math
import signal
import sys
from typing import Any

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import Float64

from diesel_ros import topics
from diesel_ros.nodes.qos import SAMPLE_QOS


class PIGovernor(Node):
    """PI speed governor: T(k) = clamp(kp·e(k) + I(k), 0, 1) with e(k) = R_ref(k+1) − R(k).

    Parameters (ROS): ``kp`` (pump position per rpm), ``ti`` (integral time, s),
    ``sample_time`` (Ts, s), ``initial_command`` (where the integrator starts, 0..1).
    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("my_controller", **kwargs)
        self.kp = float(self.declare_parameter("kp", 0.0015).value)
        self.ti = float(self.declare_parameter("ti", 0.4).value)
        self.ts = float(self.declare_parameter("sample_time", 0.1).value)
        self.integral = float(self.declare_parameter("initial_command", 0.3).value)
        if not (self.kp > 0 and self.ti > 0 and self.ts > 0 and 0 <= self.integral <= 1):
            raise ValueError("need kp, ti, sample_time > 0 and 0 <= initial_command <= 1")
        self.command = self.integral
        self.answered = 0
        self._speed: float | None = None  # this sample's inputs, None until they arrive
        self._reference: float | None = None
        self.pub = self.create_publisher(Float64, topics.PUMP_POSITION, SAMPLE_QOS)
        self.create_subscription(Float64, topics.SPEED, self.on_speed, SAMPLE_QOS)
        self.create_subscription(Float64, topics.REFERENCE_SPEED, self.on_reference, SAMPLE_QOS)

    def on_speed(self, msg: Float64) -> None:
        """R(k) of the current sample (a repeat before the sample completes replaces it)."""
        self._speed = msg.data
        self._answer_when_complete()

    def on_reference(self, msg: Float64) -> None:
        """R_ref(k+1) of the current sample."""
        self._reference = msg.data
        self._answer_when_complete()

    def _answer_when_complete(self) -> None:
        if self._speed is None or self._reference is None:
            return
        speed, reference = self._speed, self._reference
        self._speed = self._reference = None
        if math.isfinite(speed) and math.isfinite(reference):
            self.command = self.step(reference - speed)
        # else: hold the last command, but still answer, so the loop never stalls
        self.pub.publish(Float64(data=self.command))
        self.answered += 1

    def step(self, error: float) -> float:
        """One PI step on the speed error (rpm); returns T(k) in [0, 1]."""
        unclamped = self.kp * error + self.integral
        command = min(max(unclamped, 0.0), 1.0)
        winding_up = (unclamped > 1.0 and error > 0) or (unclamped < 0.0 and error < 0)
        if not winding_up:
            self.integral += self.kp * self.ts / self.ti * error
            self.integral = min(max(self.integral, 0.0), 1.0)
        return command


def main(args: list[str] | None = None) -> int:
    """Spin the governor until Ctrl-C, SIGTERM or a launch shutdown; exit code 0.

    rclpy's default signal handlers shut the context down on the first signal, wherever
    the program is: one that lands while the node is being built turns into an RCLError
    ("context is invalid"), and under ``ros2 launch`` a Ctrl-C reaches the node twice. So
    the signals only ask the spin loop to stop, and the node is destroyed on a live context.
    """
    stop: list[int] = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda signum, _frame: stop.append(signum))
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    try:
        node = PIGovernor()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        try:
            while rclpy.ok() and not stop:
                executor.spin_once(timeout_sec=0.1)
        except ExternalShutdownException:
            pass
        executor.remove_node(node)
        node.destroy_node()
    finally:
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
