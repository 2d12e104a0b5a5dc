"""What every node that drives the pump does, once: gate, answer, hold, watch, count.

A driver answers each engine sample k with one T(k) on /engine/pump_position. Around the
one thing that differs between the controller, the baseline and the NMPC (computing T
from a sample: :meth:`DriverNode.compute`), they all keep the same rules, which live
here:

- **sample gate**: act once per complete sample, whatever order the topics arrive in
  (:class:`~diesel_ros.nodes.gate.SampleGate`);
- **hold and answer**: a sample with a NaN or inf value, or one the core refuses
  (:class:`~diesel_ros.control.ControlError`), is answered with the last command, so a
  lockstep engine never waits forever for this node (counted in ``rejected``);
- **stale-input watchdog**: on the steady clock (sim time stops exactly when an input is
  missing), a sample begun but left incomplete for ``stale_periods`` periods is given
  up and answered with the held command (``stale_events``);
- **gap detection**: a sample that comes after a silence of more than ``stale_periods``
  periods counts as a gap (``gaps``) and calls :meth:`DriverNode.after_gap`, so a
  controller with histories starts them over instead of pairing a command with outputs
  from the other side of the silence.

A subclass declares its own parameters, builds its core, then calls
:meth:`DriverNode.start_driving` with the sample time and the command held before the
first sample. Your own controller can do the same (docs/examples/my_controller.py).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from std_msgs.msg import Float64

from diesel_ros import topics
from diesel_ros.control.errors import ControlError
from diesel_ros.nodes.gate import SampleGate
from diesel_ros.nodes.parameters import declare_int, node_kwargs
from diesel_ros.nodes.qos import SAMPLE_QOS

__all__ = ["DriverNode", "DriverStats"]


@dataclass(frozen=True)
class DriverStats:
    """What a driver counted, and the per-sample records a loop hands back."""

    samples: int  #: complete samples answered
    rejected: int  #: samples answered with the held command (bad input, refused)
    stale_events: int  #: begun samples given up by the watchdog
    gaps: int  #: times samples came back after a silence
    criterion: list[float] = field(default_factory=list)  #: NN_U: e_y^2 + eta e_z^2 each
    solve_ms: list[float] = field(default_factory=list)  #: NMPC: wall ms per solve
    solve_cpu_ms: list[float] = field(default_factory=list)  #: NMPC: CPU ms per solve


class DriverNode(Node):
    """Base of the nodes that answer every engine sample with a pump position.

    Subclasses implement :meth:`compute` (and, when they keep histories,
    :meth:`after_gap`); they never publish the command themselves.
    """

    def __init__(self, name: str, inputs: Sequence[str], **kwargs: object) -> None:
        super().__init__(name, **node_kwargs(kwargs))
        self._inputs = tuple(inputs)
        self.stale_periods = declare_int(self, "stale_periods", 10, 1, 10**6,
                                         "inputs older than this many periods are stale")
        self.command = 0.0  #: the command that answers the current sample (held)
        self.max_age = 0.0  #: wall s: stale_periods * Ts
        self.rejected = 0
        self.stale_events = 0
        self.gaps = 0
        self._last_sample_at: float | None = None
        self.gate: SampleGate | None = None

    def start_driving(self, sample_time: float, command: float) -> None:
        """Subscribe, publish and watch: the node answers samples from now on.

        ``command`` is what is held until the first sample has been computed (and what
        answers a first sample that is rejected).
        """
        self.command = float(command)
        self.max_age = self.stale_periods * sample_time
        self._pub = self.create_publisher(Float64, topics.PUMP_POSITION, SAMPLE_QOS)
        self.gate = SampleGate(self, self._inputs, self._on_sample)
        self.create_timer(sample_time, self.check_stale,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))

    # -- what a subclass provides ------------------------------------------------------
    def compute(self, values: dict[str, float]) -> float:
        """T(k) for the complete, finite sample ``values`` (topic -> value).

        Raise :class:`~diesel_ros.control.ControlError` to refuse the sample: the held
        command answers it instead.
        """
        raise NotImplementedError

    def after_gap(self) -> str:
        """Called before the first sample after a silence; says what was done (logged)."""
        return "nothing to restart"

    def stats(self) -> DriverStats:
        """The counters (subclasses add their per-sample records)."""
        return DriverStats(self.samples, self.rejected, self.stale_events, self.gaps)

    # -- the rules ---------------------------------------------------------------------
    @property
    def samples(self) -> int:
        """Complete samples received so far."""
        return self.gate.samples if self.gate is not None else 0

    @property
    def input_guard_rejected(self) -> int:
        """Input values the gate rejected (NaN, inf)."""
        return self.gate.guard.rejected if self.gate is not None else 0

    def _on_sample(self, values: dict[str, float], valid: bool) -> None:
        self._check_gap()
        if valid:
            try:
                self.command = float(self.compute(values))
            except ControlError as exc:
                valid = False
                self.get_logger().warning(f"input rejected: {exc}", throttle_duration_sec=2.0)
        if not valid:
            self.rejected += 1  # hold the last command; still answer, so lockstep goes on
        self._pub.publish(Float64(data=self.command))
        # The silence is counted from the answer: this node's own time on a sample (its
        # first one compiling the kernels into a cold cache) is not the engine's silence.
        self._last_sample_at = time.monotonic()

    def _check_gap(self) -> None:
        now = time.monotonic()
        last = self._last_sample_at
        if last is None or now - last <= self.max_age:
            return
        self.gaps += 1
        done = self.after_gap()
        self.get_logger().warning(
            f"engine samples back after {now - last:.1f} s (gap {self.gaps}): held "
            f"T = {self.command:.3f} meanwhile; {done}")

    def check_stale(self) -> None:
        """Wall-clock watchdog: give up a stalled sample, answering it with the held command.

        Only a begun sample can be stale (before the loop has started, a missing topic is
        only discovery; when nothing arrives at all the loop waits on someone else), and
        the topics it would have waited for were lost with a cut link or a frozen node.
        """
        if self.gate is None or self.gate.samples == 0:
            return
        stale = self.gate.stale_topics(self.max_age)
        if stale:
            self.stale_events += 1
            self.gate.abandon()
            self.get_logger().warning(f"stale inputs {stale}: holding T = {self.command:.3f}",
                                      throttle_duration_sec=2.0)
            self._pub.publish(Float64(data=self.command))
