"""``baseline`` node: PI speed governor under a static smoke-limiter map.

What production ECUs do, and what the neural controller must beat during transients:
T = min(PI(R_ref - R), T_max(R, P)), where the map T_max keeps lambda >= lambda_min from
boost pressure and speed. It takes /reference/speed (R_ref(k+1) at sample k, the same
preview the neural controller sees) and answers every engine sample.

When engine samples stop it holds its last command and its integrator (nothing is
integrated without a sample); a sample begun but left incomplete for ``stale_periods``
periods is given up and answered with the held command, so a sample after the silence is
never completed with values from before it and a lockstep engine is not left waiting.
"""

from __future__ import annotations

import sys
import time

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from std_msgs.msg import Float64

from diesel_ros import topics
from diesel_ros.control import BaselineConfig, BaselineController
from diesel_ros.nodes.gate import SampleGate
from diesel_ros.nodes.parameters import declare_dataclass, declare_int, node_kwargs
from diesel_ros.nodes.qos import SAMPLE_QOS
from diesel_ros.nodes.runtime import run_node

# The opacity reference is not used, but waited for: a sample is then whole (its
# previews published) when the command goes out, in a bag of a replay too.
INPUTS = (topics.SPEED, topics.INTAKE_PRESSURE, topics.REFERENCE_SPEED,
          topics.REFERENCE_OPACITY)


class BaselineNode(Node):
    """Wires a :class:`BaselineController` to the engine and reference topics."""

    def __init__(self, **kwargs: object) -> None:
        super().__init__("baseline", **node_kwargs(kwargs))
        stale = declare_int(self, "stale_periods", 10, 1, 10**6,
                            "inputs older than this many periods are stale")
        self.controller = BaselineController(declare_dataclass(self, BaselineConfig))
        ts = self.controller.config.sample_time
        self.max_age = stale * ts
        self.gaps = 0  # times engine samples came back after a silence > max_age
        self._last_sample_at: float | None = None
        self.create_timer(ts, self.check_stale, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.pub = self.create_publisher(Float64, topics.PUMP_POSITION, SAMPLE_QOS)
        self.gate = SampleGate(self, INPUTS, self.on_sample)
        self.command = self.controller.config.initial_integral
        self.rejected = 0
        self.get_logger().info("baseline started")

    def on_sample(self, v: dict[str, float], valid: bool) -> None:
        """Answer engine sample k with T(k); an invalid sample is answered too.

        Holding the last command on a NaN or inf input, instead of staying silent, keeps
        a lockstep engine advancing: it waits for one command per sample.
        """
        now = time.monotonic()
        if self._last_sample_at is not None and now - self._last_sample_at > self.max_age:
            self.gaps += 1
            self.get_logger().warning(
                f"engine samples back after {now - self._last_sample_at:.1f} s (gap "
                f"{self.gaps}): held T = {self.command:.3f} meanwhile")
        self._last_sample_at = now
        if valid:
            self.command = self.controller.step(
                v[topics.SPEED], v[topics.INTAKE_PRESSURE], v[topics.REFERENCE_SPEED])
        else:
            self.rejected += 1  # hold the last command, still answer the sample
        self.pub.publish(Float64(data=self.command))

    def check_stale(self) -> None:
        """Give up a sample begun more than ``max_age`` wall s ago, answering it held.

        The held command still answers the stalled sample, as the controller does: a
        lockstep engine waits for one command per sample, and the topics it would have
        waited for were lost with a cut link or a frozen node.
        """
        stale = self.gate.stale_topics(self.max_age) if self.gate.samples else []
        if stale:
            self.gate.abandon()
            self.get_logger().warning(f"stale inputs {stale}: holding T = {self.command:.3f}",
                                      throttle_duration_sec=2.0)
            self.pub.publish(Float64(data=self.command))


def main(args: list[str] | None = None) -> None:
    """``ros2 run diesel_ros baseline``: exit code 2 for a bad parameter, else 0."""
    sys.exit(run_node(BaselineNode, args))


if __name__ == "__main__":
    main()
