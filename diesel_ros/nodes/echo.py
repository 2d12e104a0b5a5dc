"""A bare rclpy echo node: the ping-pong reference of the DDS benchmarks."""

from __future__ import annotations

import sys
from typing import Any

from rclpy.node import Node
from std_msgs.msg import Float64

from diesel_ros.nodes.qos import SAMPLE_QOS
from diesel_ros.nodes.runtime import declare_executor, run_node


class Echo(Node):
    """Answers every /bench/ping with the same value on /bench/pong."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("bench_echo", **kwargs)
        declare_executor(self)
        self.pub = self.create_publisher(Float64, "/bench/pong", SAMPLE_QOS)
        self.create_subscription(Float64, "/bench/ping", self.pub.publish, SAMPLE_QOS)
        self.get_logger().info("echo started")


def main(args: list[str] | None = None) -> None:
    """``python -m diesel_ros.nodes.echo``: the other end of the DDS ping-pong benchmark."""
    sys.exit(run_node(Echo, args))


if __name__ == "__main__":
    main()
