"""An observer of a running loop: keeps every engine sample and command in memory.

The in-process and multi-process loops use it to hand the signals back to the command
that ran them, without a bag in between.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import Float64

from diesel_ros import topics
from diesel_ros.nodes.parameters import node_kwargs
from diesel_ros.nodes.qos import SAMPLE_QOS

__all__ = ["PROBED", "Probe"]

PROBED = (topics.SPEED, topics.INTAKE_PRESSURE, topics.AIRFLOW, topics.OPACITY)


class Probe(Node):
    """Keeps every engine sample, and the commands, in memory: an observer of the loop.

    Unlike a driver, an observer is not waited for, so it can lag several samples behind
    (in another process, above all): it keeps one list per topic, in DDS's per-topic
    order, and lines them up afterwards, rather than gating on complete samples. Lists
    are aligned at their ends (a late match loses only the first messages), and the
    repeats of sample 0 that the engine sends until the loop starts are dropped by their
    /clock stamps.
    """

    def __init__(self, watched: Sequence[str] = (*PROBED, topics.PUMP_POSITION),
                 name: str = "loop_probe", **kwargs: object) -> None:
        super().__init__(name, **node_kwargs(kwargs))
        self.values: dict[str, list[float]] = {t: [] for t in (*PROBED, *watched)}
        self.stamps: list[int] = []
        for topic, values in self.values.items():
            self.create_subscription(Float64, topic, lambda m, v=values: v.append(m.data),
                                     SAMPLE_QOS)
        self.create_subscription(
            ClockMsg, topics.CLOCK,
            lambda m: self.stamps.append(m.clock.sec * 1_000_000_000 + m.clock.nanosec),
            SAMPLE_QOS)

    def samples_seen(self, sample_time: float) -> int:
        """Engine samples whose every output has arrived (k = 0 .. result-1)."""
        if not self.stamps:
            return 0
        sends = min(len(self.values[t]) for t in PROBED)
        behind = len(self.stamps) - sends  # /clock goes out first, outputs follow
        last = len(self.stamps) - 1 - max(behind, 0)
        return round(self.stamps[last] * 1e-9 / sample_time) + 1 if last >= 0 else 0

    def signals(self) -> dict[str, np.ndarray]:
        """Signal name -> array, one entry per engine sample."""
        m = min(len(self.stamps), *(len(self.values[t]) for t in PROBED))
        stamps = np.asarray(self.stamps[len(self.stamps) - m:])
        keep = np.ones(m, dtype=bool)
        keep[1:] = stamps[1:] != stamps[:-1]  # repeats of sample 0
        out = {topics.SIGNAL_OF_TOPIC[t]: np.asarray(self.values[t][len(self.values[t]) - m:])
               [keep] for t in PROBED}
        out["pump_position"] = np.asarray(self.values[topics.PUMP_POSITION], dtype=float)
        return out
