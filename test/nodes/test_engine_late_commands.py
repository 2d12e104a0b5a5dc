"""The realtime engine counts late commands and unanswered samples, and publishes both.

The accounting (:class:`LateCommands`) is checked tick by tick without ROS; then a real
realtime engine meets a driver that is late on purpose: one that blocks the executor past
the engine's tick after sending, one that answers after the next /clock, one that stops.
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


def _sample(late: LateCommands, k: int) -> None:
    """/clock of sample k goes out at wall ns 1000*k."""
    late.on_sample(k, 1000 * k)


def test_nothing_counts_before_the_first_command() -> None:
    late = LateCommands()
    for k in range(5):  # the engine holds its initial position
        _sample(late, k)
        assert late.on_tick()
    assert (late.late, late.unanswered) == (0, 0)


def test_on_time_commands_are_never_late() -> None:
    late = LateCommands()
    for k in range(50):
        _sample(late, k)
        assert not late.on_command(k, 1000 * k + 10)
        assert late.on_tick()
    assert (late.late, late.unanswered) == (0, 0)


def test_a_command_sent_in_time_but_taken_after_the_tick_is_late() -> None:
    late = LateCommands()
    _sample(late, 0)
    assert not late.on_command(0, 10)
    assert late.on_tick()
    _sample(late, 1)
    assert not late.on_tick()  # sample 1's command is not in yet: unanswered
    _sample(late, 2)
    assert late.on_command(2, 1500)  # sent during sample 1, taken in 2
    assert not late.on_tick()  # and it does not answer sample 2
    assert (late.late, late.unanswered) == (1, 2)
    assert late.sample_of(1500, 2) == 1 and late.sample_of(5, 2) == 0


def test_a_driver_lagging_behind_the_clock_leaves_its_sample_unanswered() -> None:
    """The issue's case: the answers of samples 1-3 all sent after /clock 4."""
    late = LateCommands()
    _sample(late, 0)
    late.on_command(0, 10)
    late.on_tick()
    for k in (1, 2, 3):
        _sample(late, k)
        assert not late.on_tick()
    _sample(late, 4)
    for _ in range(4):  # the burst, filed (as a bag files it) under sample 4
        assert not late.on_command(4, 4100)
    assert late.on_tick()
    assert (late.late, late.unanswered) == (0, 3)


def test_a_lost_command_is_counted_once_not_for_ever() -> None:
    late = LateCommands()
    for k in range(30):
        _sample(late, k)
        if k != 10:  # the answer of sample 10 is never sent
            late.on_command(k, 1000 * k + 10)
        late.on_tick()
    assert (late.late, late.unanswered) == (0, 1)


def test_samples_the_watchdog_holds_are_not_unanswered() -> None:
    late = LateCommands()
    _sample(late, 0)
    late.on_command(0, 10)
    late.on_tick()
    for k in range(1, 11):  # a frozen driver, the watchdog has the pump
        _sample(late, k)
        late.forgive()
        assert late.on_tick()
    assert (late.late, late.unanswered) == (0, 0)


def test_without_a_source_timestamp_a_command_answers_the_current_sample() -> None:
    late = LateCommands()
    _sample(late, 0)
    assert not late.on_command(0, None)
    assert late.on_tick()
    assert late.sample_of(5, 0) == 0 and LateCommands().sample_of(5, 7) == 7


class _Driver:
    """Answers each engine sample; ``hog`` s of blocking after each answer, or a lag.

    ``hog`` > Ts keeps the (shared) executor busy past the engine's next tick after the
    command was sent: the engine then takes its tick before the command (late). ``lag``
    > 0 holds the answers and sends them ``lag`` wall s later (after the next /clock).
    """

    def __init__(self, ctx: object, value: float) -> None:
        self.node = Node("late_driver", context=ctx)
        self.value, self.hog, self.lag = value, 0.0, 0.0
        self.pending: deque[float] = deque()  # monotonic s each held answer is due
        self.seen: dict[str, list[int]] = {t: [] for t in topics.ENGINE_DIAGNOSTICS}
        self.pub = self.node.create_publisher(Float64, topics.PUMP_POSITION, SAMPLE_QOS)
        self.node.create_subscription(Float64, topics.SPEED, self._on_speed, SAMPLE_QOS)
        for topic, values in self.seen.items():
            self.node.create_subscription(Int64, topic, lambda m, v=values: v.append(m.data),
                                          SAMPLE_QOS)
        self.node.create_timer(0.005, self._send_due,
                               clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _on_speed(self, _msg: Float64) -> None:
        if self.lag > 0.0:
            self.pending.append(time.monotonic() + self.lag)
            return
        self.pub.publish(Float64(data=self.value))
        if self.hog > 0.0:
            time.sleep(self.hog)

    def _send_due(self) -> None:
        now = time.monotonic()
        while self.pending and self.pending[0] <= now:
            self.pending.popleft()
            self.pub.publish(Float64(data=self.value))


def _phase(executor, spin, engine: EngineNode, samples: int) -> tuple[int, int, int]:
    """Run ``samples`` more samples; (samples, late commands, unanswered) during them."""
    k0, late0, un0 = engine.k, engine.late_commands, engine.unanswered_samples
    assert spin(executor, lambda: engine.k >= k0 + samples, timeout=30.0)
    return (engine.k - k0, engine.late_commands - late0, engine.unanswered_samples - un0)


def test_late_and_unanswered_commands_are_counted_and_published(
        executor, spin, ros_context) -> None:
    engine = EngineNode(context=ros_context, parameter_overrides=overrides(
        mode="realtime", start_delay=0.0, wait_for_driver=True, command_timeout=5.0))
    driver = _Driver(ros_context, 0.45)
    executor.add_node(engine)
    executor.add_node(driver.node)
    n, late, unanswered = _phase(executor, spin, engine, 10)
    assert late <= 2 and unanswered <= 2  # a loaded machine may delay one, no more
    driver.hog = 0.13  # sent in time, but the engine's tick runs before it is taken
    n, late, unanswered = _phase(executor, spin, engine, 10)
    assert late >= 0.5 * n and unanswered >= late - 1
    driver.hog = 0.0
    driver.lag = 0.15  # the case: each answer sent after the next /clock
    _phase(executor, spin, engine, 1)
    n, late, unanswered = _phase(executor, spin, engine, 10)
    assert late <= 2  # filed under the next sample, so not late by the bag's rule either
    driver.lag = 0.0
    spin(executor, lambda: not driver.pending, timeout=5.0)
    _phase(executor, spin, engine, 2)
    n, late, unanswered = _phase(executor, spin, engine, 20)
    assert late <= 2 and unanswered <= 2  # caught up: counting stopped
    assert engine.stale_episodes == 0  # late is not stale: the watchdog stayed out
    # the topics carry the counts (once a second and on change), cumulative
    assert spin(executor, lambda: driver.seen[topics.LATE_COMMANDS][-1:]
                == [engine.late_commands], timeout=5.0)
    assert driver.seen[topics.UNANSWERED_SAMPLES][-1] == engine.unanswered_samples
    for values in driver.seen.values():
        assert values and values == sorted(values)


def test_a_driver_that_stops_answering_leaves_samples_unanswered(
        executor, spin, ros_context) -> None:
    engine = EngineNode(context=ros_context, parameter_overrides=overrides(
        mode="realtime", start_delay=0.0, wait_for_driver=True, command_timeout=5.0))
    driver = _Driver(ros_context, 0.45)
    executor.add_node(engine)
    executor.add_node(driver.node)
    _phase(executor, spin, engine, 5)
    driver.lag = 1e6  # holds every answer from now on (within command_timeout)
    n, late, unanswered = _phase(executor, spin, engine, 10)
    assert unanswered >= n - 2 and late == 0


def test_lockstep_never_counts_late(executor, spin, ros_context) -> None:
    engine = EngineNode(context=ros_context, parameter_overrides=overrides(
        mode="lockstep", start_delay=0.0))
    driver = _Driver(ros_context, 0.45)
    driver.hog = 0.05
    executor.add_node(engine)
    executor.add_node(driver.node)
    assert spin(executor, lambda: engine.k >= 10, timeout=20.0)
    assert engine.late_commands == 0
