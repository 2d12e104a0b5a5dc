"""Input guards of the nodes: reject bad values, and act once per complete sample.

:class:`CommandGuard` keeps NaN, inf and out-of-range values out of the core (counted and
warned, never used); :class:`SampleGate` is how a lockstep driver knows that sample k is
complete, whatever order the executor served its topics in.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence

from rclpy.node import Node
from rclpy.qos import QoSProfile

from diesel_ros.nodes.qos import SAMPLE_QOS

__all__ = ["CommandGuard", "SampleGate"]


class CommandGuard:
    """Rejects NaN, inf and out-of-range inputs: counted, warned (throttled), never used."""

    def __init__(self, node: Node, what: str, lo: float, hi: float) -> None:
        self._node, self.what, self.lo, self.hi = node, what, lo, hi
        self.rejected = 0

    def accept(self, value: float) -> bool:
        """True if ``value`` may be used; else count it and warn at most every 2 s."""
        if math.isfinite(value) and self.lo <= value <= self.hi:
            return True
        self.rejected += 1
        self._node.get_logger().warning(
            f"rejected {self.what} {value!r} (allowed [{self.lo}, {self.hi}]); holding the last "
            f"valid value ({self.rejected} rejected so far)", throttle_duration_sec=2.0)
        return False


class SampleGate:
    """Calls ``on_sample`` once per engine sample, when every watched topic has a new value.

    Lockstep drivers act on sample k only after all of its messages arrived; which topic
    the executor serves first does not matter, so the loop is deterministic across
    processes too. ``on_sample(values, valid)`` gets ``valid=False`` when any value is NaN
    or inf (rejected and counted by :attr:`guard`): the driver then holds its last
    command, but still answers, so a lockstep loop never stalls on a bad message.
    """

    def __init__(
        self,
        node: Node,
        topics: Sequence[str],
        on_sample: Callable[[dict[str, float], bool], None],
        qos: QoSProfile = SAMPLE_QOS,
    ) -> None:
        from std_msgs.msg import Float64

        self._latest: dict[str, float] = {}
        self._fresh: set[str] = set()
        self._topics = tuple(topics)
        self._on_sample = on_sample
        self.guard = CommandGuard(node, "input", -math.inf, math.inf)
        self._started_at = time.monotonic()  # wall time of the sample in progress
        self.samples = 0
        for topic in self._topics:
            node.create_subscription(
                Float64, topic, lambda msg, t=topic: self._on_message(t, msg.data), qos
            )

    def _on_message(self, topic: str, value: float) -> None:
        self._latest[topic] = value  # a repeat before completion keeps the newest
        if not self._fresh:
            self._started_at = time.monotonic()
        self._fresh.add(topic)
        if len(self._fresh) == len(self._topics):
            self._fresh.clear()
            values = dict(self._latest)
            valid = all([self.guard.accept(v) for v in values.values()])
            self.samples += 1
            self._on_sample(values, valid)

    def stale_topics(self, max_age: float) -> list[str]:
        """Topics still missing from a sample begun more than ``max_age`` wall s ago.

        Only a sample that has begun (some of its messages arrived) can be stale: when
        nothing arrives at all the loop is waiting on someone else, and a lockstep driver
        that answered anyway would push the engine ahead of its other drivers.
        """
        if not self._fresh or time.monotonic() - self._started_at <= max_age:
            return []
        return [t for t in self._topics if t not in self._fresh]

    def abandon(self) -> None:
        """Give up the sample in progress (its late topics were stale)."""
        self._fresh.clear()
