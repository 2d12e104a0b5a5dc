"""How a loop starts: the realtime engine waits for its subscribers, the reference starts
its profile at its first sample, and a lockstep engine never outruns its recorder."""

from __future__ import annotations

import time

from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import Float64, Int64

from diesel_ros import topics
from diesel_ros.nodes.engine import EngineNode
from diesel_ros.nodes.parameters import overrides
from diesel_ros.nodes.qos import SAMPLE_QOS
from diesel_ros.nodes.reference import ReferenceNode
from diesel_ros.signals.reference import acceleration_profile


def test_realtime_engine_waits_for_subscribers_then_steps(executor, spin, ros_context) -> None:
    engine = EngineNode(context=ros_context, parameter_overrides=overrides(
        mode="realtime", wait_for_subscribers=1, wait_for_clock_subscribers=1,
        start_delay=0.0))
    executor.add_node(engine)
    spin(executor, lambda: False, timeout=0.5)
    assert not engine.started and engine.k == 0  # nobody listens yet: no sample 0
    listener = Node("listener", context=ros_context)
    speeds: list[float] = []
    listener.create_subscription(Float64, topics.SPEED, lambda m: speeds.append(m.data),
                                 SAMPLE_QOS)
    listener.create_subscription(ClockMsg, topics.CLOCK, lambda m: None, SAMPLE_QOS)
    executor.add_node(listener)
    started = time.monotonic()
    assert spin(executor, lambda: len(speeds) >= 5, timeout=10.0)
    # Real time, not lockstep: no command came, yet it advanced, at most one per Ts.
    assert engine.started and engine.k >= 4
    assert engine.k <= (time.monotonic() - started) / 0.1 + 2


def test_reference_starts_its_profile_at_its_first_sample(executor, spin, ros_context) -> None:
    reference = ReferenceNode(context=ros_context)
    node = Node("clock_source", context=ros_context)
    clock = node.create_publisher(ClockMsg, topics.CLOCK, SAMPLE_QOS)
    got: list[float] = []
    node.create_subscription(Float64, topics.REFERENCE_SPEED, lambda m: got.append(m.data),
                             SAMPLE_QOS)
    executor.add_node(reference)
    executor.add_node(node)
    assert spin(executor, lambda: clock.get_subscription_count() > 0, timeout=10.0)
    profile = acceleration_profile()
    first = 57  # joins an engine that has been running for 5.7 s
    for k in range(first, first + 40):
        msg = ClockMsg()
        msg.clock.sec, msg.clock.nanosec = divmod(k * 100_000_000, 1_000_000_000)
        clock.publish(msg)
        assert spin(executor, lambda n=k - first + 1: len(got) >= n, timeout=5.0)
    assert reference.first_sample == first
    assert got == [profile.speed(i + 1) for i in range(40)]  # R_ref(k+1) from the start


class _Loop:
    """A driver that answers every sample, and a slow fake recorder that acknowledges."""

    def __init__(self, ctx: object, ack_every: float) -> None:
        self.node = Node("loop_parts", context=ctx)
        self.pub = self.node.create_publisher(Float64, topics.PUMP_POSITION, SAMPLE_QOS)
        self.ack = self.node.create_publisher(Int64, topics.RECORDER_ACK, SAMPLE_QOS)
        self.clock: list[int] = []
        self.acked: list[int] = []
        self.node.create_subscription(ClockMsg, topics.CLOCK, self.on_clock, SAMPLE_QOS)
        self.node.create_subscription(Float64, topics.SPEED, lambda m: self.pub.publish(
            Float64(data=0.4)), SAMPLE_QOS)
        self.node.create_timer(ack_every, self.on_timer)

    def on_clock(self, msg: ClockMsg) -> None:
        self.clock.append(msg.clock.sec * 1_000_000_000 + msg.clock.nanosec)

    def on_timer(self) -> None:
        if self.clock and (not self.acked or self.clock[-1] > self.acked[-1]):
            self.acked.append(self.clock[-1])
            self.ack.publish(Int64(data=self.clock[-1]))


def test_lockstep_engine_never_passes_an_unacknowledged_sample(executor, spin,
                                                               ros_context) -> None:
    engine = EngineNode(context=ros_context, parameter_overrides=overrides(
        mode="lockstep", wait_for_recorder=True, start_delay=0.0, max_samples=30))
    loop = _Loop(ros_context, ack_every=0.02)
    executor.add_node(engine)
    executor.add_node(loop.node)
    ahead: list[int] = []

    def done() -> bool:
        acked = loop.acked[-1] if loop.acked else -1
        ahead.append(engine.k * 100_000_000 - acked)
        return engine.k >= 29 and bool(loop.clock) and loop.clock[-1] == 29 * 100_000_000

    assert spin(executor, done, timeout=30.0)
    # the engine is at most one sample past what the recorder acknowledged
    assert max(ahead) <= 100_000_000
    assert sorted(set(loop.clock)) == [k * 100_000_000 for k in range(30)]
