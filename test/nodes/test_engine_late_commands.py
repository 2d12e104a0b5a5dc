"""The realtime engine counts commands that came after their sample's tick, on a topic.

The accounting (:class:`LateCommands`) is checked tick by tick without ROS; then a real
realtime engine meets a driver that answers every sample 1.5 periods late on purpose.
"""

from __future__ import annotations

import time
from collections import deque

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from std_msgs.msg import Float64, Int64

from diesel_ros import topics
from diesel_ros.nodes.engine import EngineNode, LateCommands
from diesel_ros.nodes.parameters import overrides
from diesel_ros.nodes.qos import SAMPLE_QOS


def test_nothing_is_late_before_the_first_command() -> None:
    late = LateCommands()
    assert all(late.on_tick() for _ in range(5))  # the engine holds its initial position
    assert (late.late, late.missed, late.owed) == (0, 0, 0)


def test_on_time_commands_are_never_late() -> None:
    late = LateCommands()
    for _ in range(50):
        late.on_command()
        assert late.on_tick()
    assert (late.late, late.missed) == (0, 0)


def test_one_late_answer_counts_once_and_a_catch_up_ends_it() -> None:
    late = LateCommands()
    late.on_command()
    assert late.on_tick()  # sample 0 answered in time
    assert not late.on_tick()  # sample 1 unanswered at its deadline
    late.on_command()  # sample 1's answer, late
    late.on_command()  # sample 2's, in time: the driver caught up
    assert late.on_tick()
    assert (late.late, late.missed, late.owed) == (1, 1, 0)


def test_a_driver_one_sample_behind_is_late_every_sample() -> None:
    late = LateCommands()
    late.on_command()
    late.on_tick()
    for _ in range(20):  # each period brings one command: the previous sample's
        assert not late.on_tick()
        late.on_command()
    assert late.late == 20 and late.missed == 20


def test_samples_the_watchdog_took_are_not_late() -> None:
    late = LateCommands()
    late.on_command()
    late.on_tick()
    for _ in range(10):  # a frozen driver: the watchdog forgives what is owed
        late.on_tick()
        late.forgive()
    late.on_command()  # the driver is back, answering the current sample
    assert late.on_tick()
    assert late.late == 0 and late.missed == 10


def test_what_is_owed_is_bounded_by_the_queue() -> None:
    late = LateCommands()
    late.on_command()
    for _ in range(10 * LateCommands.MAX_OWED):
        late.on_tick()
    assert late.owed == LateCommands.MAX_OWED


class _SlowDriver:
    """Answers each engine sample ``delay`` wall s later (0: in the callback itself)."""

    def __init__(self, ctx: object, value: float) -> None:
        self.node = Node("slow_driver", context=ctx)
        self.value, self.delay = value, 0.0
        self.pending: deque[float] = deque()  # monotonic s each answer is due
        self.late_topic: list[int] = []
        self.pub = self.node.create_publisher(Float64, topics.PUMP_POSITION, SAMPLE_QOS)
        self.node.create_subscription(Float64, topics.SPEED, self._on_speed, SAMPLE_QOS)
        self.node.create_subscription(Int64, topics.LATE_COMMANDS,
                                      lambda m: self.late_topic.append(m.data), SAMPLE_QOS)
        self.node.create_timer(0.005, self._send_due,
                               clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _on_speed(self, _msg: Float64) -> None:
        if self.delay <= 0.0:
            self.pub.publish(Float64(data=self.value))
        else:
            self.pending.append(time.monotonic() + self.delay)

    def _send_due(self) -> None:
        now = time.monotonic()
        while self.pending and self.pending[0] <= now:
            self.pending.popleft()
            self.pub.publish(Float64(data=self.value))


def test_a_driver_that_answers_late_is_counted_and_published(
        executor, spin, ros_context) -> None:
    engine = EngineNode(context=ros_context, parameter_overrides=overrides(
        mode="realtime", start_delay=0.0, wait_for_driver=True, command_timeout=5.0))
    driver = _SlowDriver(ros_context, 0.45)
    executor.add_node(engine)
    executor.add_node(driver.node)
    assert spin(executor, lambda: engine.k >= 10, timeout=20.0)
    on_time = engine.late_commands
    assert on_time <= 2  # a loaded machine may delay one; a steady count would be a bug
    driver.delay = 0.15  # 1.5 periods: every answer comes after the next tick
    k0, late0 = engine.k, engine.late_commands
    assert spin(executor, lambda: engine.k >= k0 + 20, timeout=20.0)
    late_samples = engine.k - k0
    assert engine.late_commands - late0 >= 0.7 * late_samples
    assert engine.stale_episodes == 0  # late is not stale: the watchdog stayed out
    driver.delay = 0.0
    spin(executor, lambda: not driver.pending, timeout=5.0)
    k1, late1 = engine.k, engine.late_commands
    assert spin(executor, lambda: engine.k >= k1 + 20, timeout=20.0)
    assert engine.late_commands - late1 <= 3  # caught up: counting stopped
    # the topic carries the count (once a second and on change)
    assert spin(executor, lambda: bool(driver.late_topic)
                and driver.late_topic[-1] == engine.late_commands, timeout=5.0)
    assert driver.late_topic == sorted(driver.late_topic)  # cumulative


def test_lockstep_never_counts_late(executor, spin, ros_context) -> None:
    engine = EngineNode(context=ros_context, parameter_overrides=overrides(
        mode="lockstep", start_delay=0.0))
    driver = _SlowDriver(ros_context, 0.45)
    driver.delay = 0.05
    executor.add_node(engine)
    executor.add_node(driver.node)
    assert spin(executor, lambda: engine.k >= 10, timeout=20.0)
    assert engine.late_commands == 0
