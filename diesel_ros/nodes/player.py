"""player: replay a bag's topics with their recorded timing, faster, or in lockstep.

Messages are published raw, one sample (every message sharing a log time) at a time:
``mode:=timed`` at the recorded spacing divided by ``rate``, ``mode:=fast`` one sample
per executor turn, ``mode:=lockstep`` the next sample each time ``pace_topic`` gets a
message: /engine/speed (the default) so that an engine, physical or neural, sees the
recorded input sequence sample by sample, /engine/pump_position so that a controller
sees the recorded engine outputs sample by sample and nothing is lost however slow it
is, or /recorder/ack so that, in addition, a recorder holds each whole sample (the
controller's answer and the reference previews) before the next one goes out. /clock is
published from the log times, except when an engine paces the replay.
``timed`` and ``fast`` do not wait for subscribers: one slower than the player loses
what exceeds its queue (docs/ROS.md); lockstep is the lossless mode.
The player ends when the bag is done and,
with ``exit_on_end`` (the default), ends the process too.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Iterator
from typing import Any

from rcl_interfaces.msg import ParameterDescriptor, ParameterType
from rclpy._rclpy_pybind11 import RCLError
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import Float64, Int64

from diesel_ros.bag import BagError, bag_info, encode_clock, iter_raw
from diesel_ros.nodes.options import ReplayMode
from diesel_ros.nodes.parameters import (
    ParameterError,
    declare_bool,
    declare_choice,
    declare_float,
    declare_str,
    use_sim_time_overrides,
)
from diesel_ros.nodes.qos import SAMPLE_QOS
from diesel_ros.nodes.runtime import run_node
from diesel_ros.topics import CLOCK, PUMP_POSITION, RECORDER_ACK, SPEED

Sample = tuple[int, list[tuple[str, bytes]]]


class Player(Node):
    """Replay a bag; :attr:`done` turns true after its last sample is published."""

    def __init__(self, **kwargs: Any) -> None:
        overrides = [*use_sim_time_overrides(), *kwargs.pop("parameter_overrides", [])]
        super().__init__("player", parameter_overrides=overrides, **kwargs)
        bag = declare_str(self, "bag", "", "bag directory to replay")
        self._mode = declare_choice(self, "mode", ReplayMode.TIMED, "pacing")
        self._rate = declare_float(self, "rate", 1.0, 1e-3, 1e3, "speed-up of mode timed")
        wanted = _declare_names(self, "topics", "topics to replay (unset: all)")
        remap = _declare_names(self, "remap", "topic renames, 'from:=to'")
        clock = declare_bool(self, "publish_clock", True,
                             "publish /clock (in lockstep only when paced by the command)")
        pace = declare_str(self, "pace_topic", SPEED, "topic whose messages pace lockstep")
        self._start_delay = declare_float(self, "start_delay", 1.0, 0.0, 60.0,
                                          "lockstep: wall s from all matched to sample 0")
        self._wait_s = declare_float(self, "wait_for_subscribers", 5.0, 0.0, 3600.0, "wall s")
        self._exit_on_end = declare_bool(self, "exit_on_end", True, "end the process when done")
        renames = _parse_remap(remap)
        if not bag:
            raise ParameterError("parameter 'bag' is required: the bag directory to replay")
        try:
            types = {t.name: t.msgtype for t in bag_info(bag).topics}
        except BagError as exc:
            raise ParameterError(f"parameter 'bag': {exc}") from exc
        if unknown := sorted(set(wanted) - set(types)):
            raise ParameterError(f"parameter 'topics': {unknown} not in the bag ({sorted(types)})")
        skip = {pace, CLOCK} if self._mode is ReplayMode.LOCKSTEP else set()
        replayed = [t for t in (wanted or types) if t not in skip]
        self._outputs = {
            t: self.create_publisher(_message_class(types[t]), renames.get(t, t), SAMPLE_QOS)
            for t in replayed
        }
        self._clock_pub = None
        # Paced by an engine output, the player feeds an engine, which owns /clock; paced
        # by the command, it plays the engine's part for a controller and owns /clock.
        owns_clock = self._mode is not ReplayMode.LOCKSTEP or pace in (PUMP_POSITION, RECORDER_ACK)
        if clock and owns_clock and CLOCK not in replayed:
            self._clock_pub = self.create_publisher(ClockMsg, CLOCK, SAMPLE_QOS)
        if self._mode is ReplayMode.LOCKSTEP:
            pace_type = Int64 if pace == RECORDER_ACK else Float64
            self.create_subscription(pace_type, pace, self._on_pace, SAMPLE_QOS, raw=True)
        self._messages = iter_raw(bag, replayed)
        self._samples: Iterator[Sample] = _by_sample(self._messages)
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._created_ns = self._steady.now().nanoseconds
        self._matched_ns: int | None = None
        self._pace = pace
        self._resend: Any = None
        self._first: Sample | None = None
        self._start_ns = 0
        self._first_log_ns: int | None = None
        self._next: Sample | None = None
        self.started = False
        self.done = False
        self.published = 0
        period = {ReplayMode.TIMED: 0.002, ReplayMode.FAST: 0.0,
                  ReplayMode.LOCKSTEP: 0.05}[self._mode]
        self._timer = self.create_timer(period, self._tick, clock=self._steady)
        self.get_logger().info(f"started: replaying {len(replayed)} topics of {bag} ({self._mode})")

    def _ready(self) -> bool:
        """Start once every replayed topic (and /clock) has a subscriber, or the wait is over.

        /clock counts too: a node paced by it (the reference) would otherwise miss the
        first samples. In lockstep the pacing node must exist too, and everyone gets
        ``start_delay`` more to match the topics among themselves (the reference's
        previews to the controller), since the first sample is sent only once.
        """
        publishers = [*self._outputs.values(), *([self._clock_pub] if self._clock_pub else [])]
        matched = all(p.get_subscription_count() for p in publishers)
        if self._mode is ReplayMode.LOCKSTEP:
            matched = matched and self.count_publishers(self._pace) > 0
        now = self._steady.now().nanoseconds
        if matched:
            self._matched_ns = self._matched_ns or now
            return (self._mode is not ReplayMode.LOCKSTEP
                    or now - self._matched_ns >= self._start_delay * 1e9)
        self._matched_ns = None
        waited = (self._steady.now().nanoseconds - self._created_ns) / 1e9
        if waited < self._wait_s:
            return False
        self.get_logger().warning("starting although not every topic has a subscriber")
        return True

    def _tick(self) -> None:
        if not self.started:
            if not self._ready():
                return
            self.started = True
            self._start_ns = self._steady.now().nanoseconds
            if self._mode is ReplayMode.LOCKSTEP:
                self._timer.cancel()
                self._first = self._publish_next()
                # Until the first answer, re-send the first sample every second, as the
                # engine does with its sample 0: a node whose inputs matched late still
                # gets it (readers drop the identical repeats).
                self._resend = self.create_timer(1.0, self._resend_first, clock=self._steady)
                return
        if self._mode is ReplayMode.FAST:
            self._publish_next()
        elif self._mode is ReplayMode.TIMED:
            now = self._steady.now().nanoseconds
            while not self.done and self._due_ns() <= now:
                self._publish_next()

    def _on_pace(self, _raw: bytes) -> None:
        if self._resend is not None:
            self._resend.cancel()
            self._resend = None
        if self.started and not self.done:
            self._publish_next()

    def _resend_first(self) -> None:
        if self._resend is not None and self._first is not None:
            self._send(self._first)

    def _peek(self) -> Sample | None:
        if self._next is None:
            try:
                self._next = next(self._samples, None)
            except BagError as exc:
                self.get_logger().error(f"replay stopped: {exc}")
        return self._next

    def _due_ns(self) -> int:
        sample = self._peek()
        if sample is None:
            return 0
        if self._first_log_ns is None:
            self._first_log_ns = sample[0]
        return self._start_ns + round((sample[0] - self._first_log_ns) / self._rate)

    def _publish_next(self) -> Sample | None:
        sample = self._peek()
        if sample is None:
            self._finish()
            return None
        self._next = None
        self._send(sample)
        return sample

    def _send(self, sample: Sample) -> None:
        log_time, messages = sample
        try:
            if self._clock_pub is not None:
                self._clock_pub.publish(encode_clock(log_time))
            for topic, data in messages:
                self._outputs[topic].publish(data)
        except RCLError:
            if self.context.ok():
                raise  # a signal may shut the context down mid-callback: only then quiet
            return
        self.published += len(messages)

    def _finish(self) -> None:
        self.done = True
        self._timer.cancel()
        self.get_logger().info(f"replay done: {self.published} messages")
        if self._exit_on_end:
            for publisher in self._outputs.values():
                publisher.wait_for_all_acked(Duration(seconds=2.0))
            self.context.try_shutdown()

    def destroy_node(self) -> None:
        """Close the bag file, then destroy the node as rclpy does."""
        self._messages.close()  # closes the bag file
        super().destroy_node()


def _by_sample(messages: Iterator[Any]) -> Iterator[Sample]:
    """Group consecutive messages that share a log time: one sample of the loop."""
    batch: list[tuple[str, bytes]] = []
    current = None
    for topic, _, log_time, data in messages:
        if batch and log_time != current:
            yield current, batch
            batch = []
        current = log_time
        batch.append((topic, data))
    if batch:
        yield current, batch


def _declare_names(node: Node, name: str, description: str) -> list[str]:
    """A string-array parameter that is unset by default.

    (``declare_str_list`` with an empty default declares a BYTE_ARRAY in rclpy 9.1.2, which
    then refuses a list of strings.)
    """
    desc = ParameterDescriptor(description=description, type=ParameterType.PARAMETER_STRING_ARRAY,
                               read_only=True)  # start-only, as every parameter of the player
    value: list[str] | None = node.declare_parameter(name, Parameter.Type.STRING_ARRAY, desc).value
    return [str(v) for v in (value or [])]


def _parse_remap(pairs: list[str]) -> dict[str, str]:
    renames = {}
    for pair in pairs:
        old, sep, new = pair.partition(":=")
        if not sep or not old or not new:
            raise ParameterError(f"parameter 'remap': {pair!r} is not 'from:=to'")
        renames[old] = new
    return renames


def _message_class(msgtype: str) -> Any:
    try:
        pkg, _, name = msgtype.split("/")
        return getattr(importlib.import_module(f"{pkg}.msg"), name)
    except (ValueError, ImportError, AttributeError) as exc:
        raise ParameterError(f"parameter 'bag': message type {msgtype} is not installed") from exc


def main(args: list[str] | None = None) -> None:
    """``ros2 run diesel_ros player``: with ``exit_on_end`` it ends when the bag is done."""
    sys.exit(run_node(Player, args))


if __name__ == "__main__":
    main()
