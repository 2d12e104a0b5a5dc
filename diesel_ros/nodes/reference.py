"""``reference`` node: the speed reference R_ref and the opacity constraint Op_ref.

Paced by the engine's /clock: when sample k starts it publishes R_ref(k + speed_lead) on
/reference/speed and Op_ref(k + opacity_lead) on /reference/opacity, the previews that
eq. (23) needs (R_ref(k+1) and Op_ref(k+d)). The profile is a YAML file of holds, steps
and ramps (config/profiles/); none given means the accelerations of the paper's Fig. 11.
"""

from __future__ import annotations

import sys

from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import Float64

from diesel_ros import topics
from diesel_ros.nodes.parameters import (
    ParameterError,
    declare_bool,
    declare_float,
    declare_int,
    declare_str,
    node_kwargs,
)
from diesel_ros.nodes.qos import SAMPLE_QOS
from diesel_ros.nodes.runtime import run_node
from diesel_ros.signals.reference import ProfileError, ReferenceProfile, acceleration_profile


class ReferenceNode(Node):
    """Publishes the reference previews of each engine sample."""

    def __init__(self, **kwargs: object) -> None:
        super().__init__("reference", **node_kwargs(kwargs))
        path = declare_str(self, "profile_file", "", "profile YAML (empty: paper Fig. 11)")
        ts = declare_float(self, "sample_time", 0.1, 1e-4, 10.0, "engine sample period Ts, s")
        self.speed_lead = declare_int(self, "speed_lead", 1, 0, 100, "R_ref preview, samples")
        self.opacity_lead = declare_int(self, "opacity_lead", 4, 0, 100,
                                          "Op_ref preview, samples (the delay d)")
        self.repeat = declare_bool(self, "repeat", False, "start the profile over at its end")
        try:
            self.profile = (ReferenceProfile.from_yaml(path) if path
                            else acceleration_profile(sample_time=ts))
        except ProfileError as exc:
            raise ParameterError(f"profile_file '{path}': {exc}") from exc
        if abs(self.profile.sample_time - ts) > 1e-9:
            raise ParameterError(f"profile sample_time {self.profile.sample_time} s differs "
                                   f"from the node's sample_time {ts} s")
        self.ts = ts
        self.first_sample: int | None = None
        self.speed_pub = self.create_publisher(Float64, topics.REFERENCE_SPEED, SAMPLE_QOS)
        self.opacity_pub = self.create_publisher(Float64, topics.REFERENCE_OPACITY, SAMPLE_QOS)
        self.create_subscription(ClockMsg, topics.CLOCK, self.on_clock, SAMPLE_QOS)
        self.get_logger().info(
            f"reference started: {self.profile.n_samples} samples, repeat={self.repeat}")

    def sample(self, k: int) -> int:
        """Profile index of engine sample ``k``: the profile starts at our first sample."""
        k -= self.first_sample or 0
        return k % self.profile.n_samples if self.repeat else k

    def on_clock(self, msg: ClockMsg) -> None:
        """Publish the previews of the sample that /clock just announced."""
        # A repeated k (the engine re-sends sample 0 until someone answers) is answered
        # again: a driver that missed the first previews may be what the engine waits for.
        k = round((msg.clock.sec + msg.clock.nanosec * 1e-9) / self.ts)
        if self.first_sample is None:
            # A reference that joins a running engine starts its profile there, not
            # part-way through it (lockstep always starts at 0).
            self.first_sample = k
            if k:
                self.get_logger().info(f"profile starts at engine sample {k}")
        self.speed_pub.publish(Float64(data=self.profile.speed(self.sample(k + self.speed_lead))))
        self.opacity_pub.publish(
            Float64(data=self.profile.opacity(self.sample(k + self.opacity_lead))))


def main(args: list[str] | None = None) -> None:
    """``ros2 run diesel_ros reference``: the reference previews, paced by /clock."""
    sys.exit(run_node(ReferenceNode, args))


if __name__ == "__main__":
    main()
