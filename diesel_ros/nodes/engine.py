"""``engine`` node: the plant (virtual engine or identified neural model) on ROS topics.

Publishes /clock and the /engine/* outputs of each sample, takes /engine/pump_position.
``mode:=lockstep`` advances one sample per command (deterministic, as fast as messages
flow); ``mode:=realtime`` advances on a wall-clock timer at 1/Ts holding the last command.

In realtime a command watchdog guards the loop: once a command older than
``command_timeout`` is all the engine has, it applies the limp-home governor of
:mod:`diesel_ros.control.limp_home` (logged and counted per episode) until a fresh command
arrives. Whatever it applied over sample k goes out on /engine/applied_pump_position in
both modes, before sample k+1's /clock, so a bag files it under sample k.

In realtime the engine also counts the commands taken after the tick of the sample they
were sent in, and the samples that went on without a command of their own
(:class:`LateCommands`), and publishes both, the stale episodes and the overruns on
/engine/diagnostics/* (std_msgs/Int64, cumulative) once a second and whenever one changes.

The node itself holds what both modes share (the plant, the topics, the command guard,
stepping and publishing a sample); each mode is one small class that decides *when* a
sample advances: :class:`LockstepPacing` and :class:`RealtimePacing`. Every parameter is
read at start only.
"""

from __future__ import annotations

import sys
import time
from collections import deque
from collections.abc import Callable

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.subscription import MessageInfo
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import Float64, Int64

from diesel_ros import topics
from diesel_ros.bag.cdr import decode_int64
from diesel_ros.control.limp_home import LimpHome, LimpHomeConfig
from diesel_ros.engine import EngineConfig, EngineError, PlantOutput
from diesel_ros.nodes.gate import CommandGuard
from diesel_ros.nodes.options import EngineMode, PlantKind
from diesel_ros.nodes.parameters import (
    declare_bool,
    declare_choice,
    declare_dataclass,
    declare_float,
    declare_int,
    declare_str,
    node_kwargs,
)
from diesel_ros.nodes.plant_factory import build_plant
from diesel_ros.nodes.qos import SAMPLE_QOS
from diesel_ros.nodes.runtime import declare_executor, run_node


class EngineNode(Node):
    """Owns sample time: sample k is published with /clock = k*Ts, then its outputs."""

    def __init__(self, **kwargs: object) -> None:
        super().__init__("engine", **node_kwargs(kwargs))
        self.mode = declare_choice(self, "mode", EngineMode.LOCKSTEP, "how samples advance")
        plant_kind = declare_choice(self, "plant", PlantKind.PHYSICS, "plant behind the topics")
        model = declare_str(self, "model", "", "model directory for plant:=neural")
        self.max_samples = declare_int(self, "max_samples", 0, 0, 10**9,
                                       "stop advancing after this many samples (0: never)")
        republish = declare_float(self, "republish_period", 1.0, 0.01, 60.0,
                                  "lockstep: wall s between checks for newly matched nodes")
        self.wait_for = declare_int(self, "wait_for_subscribers", 1, 0, 100,
                                    "send sample 0 once this many subscribe to the outputs")
        self.wait_for_clock = declare_int(self, "wait_for_clock_subscribers", 0, 0, 100,
                                          "and this many to /clock (the reference, ...)")
        self.start_delay = declare_float(self, "start_delay", 0.5, 0.0, 60.0,
                                         "wall s from ready to sample 0")
        wait_for_driver = declare_bool(
            self, "wait_for_driver", False,
            "realtime: start only once a /engine/pump_position publisher exists")
        wait_for_recorder = declare_bool(
            self, "wait_for_recorder", False,
            "lockstep: advance only past samples the recorder acknowledged (/recorder/ack)")
        command_timeout = declare_float(
            self, "command_timeout", 0.5, 0.0, 3600.0,
            "realtime: wall s after the last command before the limp-home governor "
            "takes over (0: never)")
        executor = declare_executor(self)
        config = declare_dataclass(self, EngineConfig)
        self.plant = build_plant(plant_kind, model, config,
                                 compiled=self.mode == EngineMode.LOCKSTEP)
        self._out_pubs = {t: self.create_publisher(Float64, t, SAMPLE_QOS)
                          for t in topics.ENGINE_OUTPUTS}
        self._clock_pub = self.create_publisher(ClockMsg, topics.CLOCK, SAMPLE_QOS)
        self._applied_pub = self.create_publisher(Float64, topics.APPLIED_PUMP_POSITION,
                                                  SAMPLE_QOS)
        # With its source timestamp (which sample it was sent in), where the executor gives
        # one: the EventsExecutor hands callbacks no message info.
        self._command_sub = self.create_subscription(
            Float64, topics.PUMP_POSITION,
            self.on_command if executor == "events" else self.on_command_info, SAMPLE_QOS)
        self.guard = CommandGuard(self, "pump_position", 0.0, 1.0)
        self.k = 0
        self.command = config.initial_pump_position  # held until a valid command arrives
        self.applied = self.command  # what the plant got over the current sample
        self.last_command_at: float | None = None  # monotonic s of the newest valid one
        self.finished = False  # max_samples reached
        self.started = False
        self.output = self.plant.reset()
        self._ready_at: float | None = None
        # Logged first: the first log line of a process opens its log file (about 20 ms),
        # which must not delay the realtime timer's first tick.
        self.get_logger().info(
            f"engine started: plant={plant_kind} mode={self.mode} Ts={self.plant.sample_time} s")
        self.pacing: LockstepPacing | RealtimePacing = (
            RealtimePacing(self, command_timeout, wait_for_driver)
            if self.mode is EngineMode.REALTIME
            else LockstepPacing(self, republish, wait_for_recorder))

    # -- what the harness and the benchmarks read ----------------------------------------
    @property
    def rejected_commands(self) -> int:
        """Pump commands refused (NaN, inf, outside [0, 1]); the last valid one was held."""
        return self.guard.rejected

    def subscriber_counts(self) -> tuple[int, int]:
        """(subscribers of /engine/speed, subscribers of /clock): what sample 0 waits for."""
        return (self._out_pubs[topics.SPEED].get_subscription_count(),
                self._clock_pub.get_subscription_count())

    @property
    def stale_episodes(self) -> int:
        """Realtime: times the limp-home governor took over (always 0 in lockstep)."""
        return self.pacing.stale_episodes

    @property
    def overruns(self) -> int:
        """Realtime: ticks more than one period late (always 0 in lockstep)."""
        return self.pacing.overruns

    @property
    def late_commands(self) -> int:
        """Realtime: commands taken after their sample's tick (always 0 in lockstep)."""
        return self.pacing.late.late

    @property
    def unanswered_samples(self) -> int:
        """Realtime: samples that went on without a command of their own (0 in lockstep)."""
        return self.pacing.late.unanswered

    @property
    def tick_lateness(self) -> deque[float]:
        """Realtime: wall s each tick came after its deadline (empty in lockstep)."""
        return self.pacing.tick_lateness

    # -- shared by both modes ------------------------------------------------------------
    def ready(self, now: float, driver: bool) -> bool:
        """Whether the loop is matched: subscribers (and a driver), then start_delay."""
        speed, clock = self.subscriber_counts()
        ready = (speed >= self.wait_for and clock >= self.wait_for_clock and
                 (not driver or self.count_publishers(topics.PUMP_POSITION) > 0))
        if not ready:
            self._ready_at = None
            return False
        # Each topic is matched on its own: give the others start_delay to follow.
        self._ready_at = self._ready_at or now
        return now - self._ready_at >= self.start_delay

    def on_command(self, msg: Float64, source_ns: int | None = None) -> None:
        """Take the pump position (a bad one is refused and the last one held).

        ``source_ns`` is when it was published (wall ns), for the late-command count.
        """
        if not self.started:
            self.get_logger().debug(f"first command {msg.data}")
        if self.guard.accept(msg.data):
            self.command = float(msg.data)
            self.last_command_at = time.monotonic()
        self.pacing.on_command(source_ns)

    def on_command_info(self, msg: Float64, info: MessageInfo) -> None:
        """:meth:`on_command` with the message's source timestamp."""
        self.on_command(msg, info.get("source_timestamp"))

    def apply(self, command: float) -> None:
        """Fix the command of the current sample and publish it (before sample k+1)."""
        self.applied = command
        self._applied_pub.publish(Float64(data=command))

    def advance(self) -> None:
        """Step the plant with the applied command and publish sample k+1.

        Stops at ``max_samples``, and says so once. A plant fault is logged and the
        sample not advanced, rather than raised out of the executor's callback.
        """
        if self.max_samples and self.k + 1 >= self.max_samples:
            if not self.finished:
                self.finished = True
                self.get_logger().info(
                    f"reached max_samples = {self.max_samples} (last sample k = {self.k}): "
                    "no further samples")
            return
        try:
            self.output = self.plant.step(self.applied)
        except EngineError as exc:  # a plant fault must not kill the loop silently
            self.get_logger().error(f"plant step failed at sample {self.k}: {exc}")
            return
        self.k += 1
        self.publish_sample(self.output)

    def sample_ns(self, k: int) -> int:
        """Sim time of sample k, ns."""
        return round(k * self.plant.sample_time * 1e9)

    def publish_sample(self, out: PlantOutput) -> None:
        """Publish /clock = k*Ts first, then the outputs of sample k.

        /clock marks the start of sample k: the reference answers it with the previews
        of sample k, which the drivers wait for together with the outputs.
        """
        stamp = ClockMsg()
        ns = self.sample_ns(self.k)
        stamp.clock.sec, stamp.clock.nanosec = divmod(ns, 1_000_000_000)
        self.pacing.late.on_sample(self.k, time.time_ns())  # the clock DDS stamps with
        self._clock_pub.publish(stamp)
        for topic, value in zip(topics.ENGINE_OUTPUTS, _values(out), strict=True):
            self._out_pubs[topic].publish(Float64(data=value))

    def matched(self) -> tuple[int, ...]:
        """DDS matches now: readers of /clock and of each output, writers of the command.

        Counted on this node's own endpoints (what DDS delivers to), not from the graph.
        """
        return (self._clock_pub.get_subscription_count(),
                *(p.get_subscription_count() for p in self._out_pubs.values()),
                self._command_sub.get_publisher_count())

    def debug_matching(self) -> str:
        """Who is matched, for the debug line of a (re-)sent sample 0."""
        return ("subscribers per output: "
                f"{[p.get_subscription_count() for p in self._out_pubs.values()]}, "
                f"/clock {self._clock_pub.get_subscription_count()}, "
                f"pump publishers {self.count_publishers(topics.PUMP_POSITION)}")


class LateCommands:
    """Realtime: commands that missed their sample, and samples that went without one.

    A driver answers sample k with one command, due before the tick that ends sample k.
    Messages carry no sample number, so a command is given the sample that was current
    when it was *published* (its DDS source timestamp against the wall times at which the
    engine sent each /clock), the rule the recorder files it by. Two counts follow:

    - ``late``: commands published during sample k but taken by the engine only after
      k's tick (slow delivery, or an engine that woke with its tick and the command both
      ready): the bag files the command under k, yet k went on with the held one;
    - ``unanswered``: ticks that found no command published during their sample, however
      it came to be missing: late as above, or published only after the next /clock by
      a driver lagging behind it (its answer is then filed, and taken, one sample late),
      or never sent. A driver that stays exactly one sample behind cannot be told from an
      on-time one this way; no bag can tell it either.

    Nothing counts before the first command (the engine holds its initial position) nor
    while the watchdog holds the pump (a stale episode, counted as such). Without source
    timestamps (the EventsExecutor gives none) a command is given the current sample.
    ROS-free, so the accounting is tested without timers.
    """

    def __init__(self) -> None:
        self.late = 0  #: commands taken after the tick of the sample they were sent in
        self.unanswered = 0  #: ticks that found no command of their own sample
        self._sent: deque[tuple[int, int]] = deque(maxlen=256)  # (k, wall ns of /clock k)
        self._answered = False  # a command of the current sample has arrived
        self._active = False  # a command has ever arrived

    def on_sample(self, k: int, wall_ns: int) -> None:
        """/clock of sample ``k`` goes out now (``wall_ns``: the publisher's clock)."""
        self._sent.append((k, wall_ns))

    def sample_of(self, source_ns: int, current: int) -> int:
        """The sample that was current when a command was published at ``source_ns``."""
        for k, sent_ns in reversed(self._sent):
            if sent_ns <= source_ns:
                return k
        return self._sent[0][0] - 1 if self._sent else current

    def on_command(self, current: int, source_ns: int | None) -> bool:
        """A command (valid or refused) is taken during sample ``current``; whether late."""
        self._active = True
        sample = current if not source_ns else self.sample_of(source_ns, current)
        if sample < current:
            self.late += 1
            return True
        self._answered = True
        return False

    def on_tick(self) -> bool:
        """The current sample's deadline: whether its command came; a new sample starts."""
        answered = self._answered or not self._active
        if not answered:
            self.unanswered += 1
        self._answered = False
        return answered

    def forgive(self) -> None:
        """The watchdog holds the pump: this sample is the episode's, not unanswered."""
        self._answered = True


class TickDeadlines:
    """Realtime: how late each tick of the engine's timer came, and the overruns.

    Each tick's deadline is read from the rcl timer that fires it, never re-derived.
    rcl (``rcl_timer_call_with_info``, rcl/src/rcl/timer.c) moves a timer's next call on
    by one period as it runs a call and, when that call came a period or more late, on to
    the first point of its own grid after the moment it ran it: the missed calls are
    skipped, the phase is kept. That moment is rcl's clock reading, taken before the
    executor reaches the Python callback, so the node cannot redo the skip from its own
    reading: a call rcl ran just before a grid point whose callback begins just after it
    moved the node's grid one period past the timer's, and every tick after read about
    -Ts (9-10 ms of jitter at 100 Hz). So after each tick the next deadline is taken as
    now plus the timer's time until its next call (off by the microseconds between the
    two readings, not more), and a tick's lateness is its start against the deadline read
    at the tick before. ROS-free (the timer and the clock are handed in), so it is tested
    with a fake of both.
    """

    def __init__(self, period: float, clock: Callable[[], float] = time.monotonic,
                 keep: int = 1_000_000) -> None:
        self.period = period
        self.overruns = 0  #: ticks more than one period late
        self.lateness: deque[float] = deque(maxlen=keep)  #: s each tick came after its deadline
        self._clock = clock
        self._until_next: Callable[[], int | None] | None = None
        self._deadline = 0.0

    def start(self, until_next: Callable[[], int | None]) -> None:
        """The timer was just created: ``until_next`` (its ns until the next call) is read."""
        self._until_next = until_next
        self._deadline = self._next_deadline(self._clock())

    def on_tick(self) -> bool:
        """A tick begins: keep its lateness; whether it came more than a period late."""
        now = self._clock()
        late, self._deadline = now - self._deadline, self._next_deadline(now)
        self.lateness.append(late)
        if late <= self.period:
            return False
        self.overruns += 1
        return True

    def _next_deadline(self, now: float) -> float:
        if self._until_next is None:
            raise RuntimeError("TickDeadlines.start(timer) was not called before a tick")
        until = self._until_next()
        if until is None:  # a cancelled timer calls no more: the grid it had
            return self._deadline + self.period
        return now + until * 1e-9


class LockstepPacing:
    """Lockstep: sample k+1 goes out once sample k has its command (and its ack).

    Sample 0 goes out once the driver (a pump_position publisher) and enough subscribers
    are matched. Until the first command it goes out again only for someone who matched
    since it was sent (checked every ``republish`` wall s), so a driver or recorder that
    joins late can still start the loop. A driver that is merely slow with its first
    answer (a cold numba cache, a loaded machine) never sees sample 0 twice: answering
    both copies would leave one command too many in the pipe, and every later sample
    would take its predecessor's command, a result that depended on wall-clock time.
    Only after ``UNANSWERED_S`` without any answer is sample 0 re-sent regardless (and a
    warning says why), for an answer lost in a discovery race. With
    ``wait_for_recorder`` the engine also waits for the recorder's acknowledgment of
    sample k (/recorder/ack), so the bag never falls behind however slow the disk.
    """

    stale_episodes = 0  # no command watchdog: lockstep waits for the command
    overruns = 0
    UNANSWERED_S = 60.0  #: wall s without a first command before sample 0 is re-sent anyway
    late: LateCommands  # never counts: lockstep waits for the command

    def __init__(self, engine: EngineNode, republish: float, wait_for_recorder: bool) -> None:
        self._engine = engine
        self._republish = republish
        self._wait_for_recorder = wait_for_recorder
        self.tick_lateness: deque[float] = deque(maxlen=0)
        self.late = LateCommands()
        self.acked_ns = -1  # newest sample the recorder acknowledged (sim ns)
        self._commanded = False  # a command for the current sample has arrived
        self._sent_zero_at: float | None = None
        self._first_sent_at: float | None = None
        self._matched_at_send: tuple[int, ...] = ()
        if wait_for_recorder:  # raw: the ack is on every sample's path, struct decodes it
            engine.create_subscription(Int64, topics.RECORDER_ACK, self.on_ack_raw, SAMPLE_QOS,
                                       raw=True)
        self._resend = engine.create_timer(0.01, self.on_resend,
                                           clock=Clock(clock_type=ClockType.STEADY_TIME))

    def on_command(self, _source_ns: int | None = None) -> None:
        """The first command of a sample is the one applied; then try to advance."""
        if not self._commanded:
            self._commanded = True
            self._engine.apply(self._engine.command)
        self._try_advance()

    def on_ack_raw(self, raw: bytes) -> None:
        """The recorder holds every output of the sample at the ack's sim ns.

        Read raw (the ack is on every sample's path); a malformed ack is logged and ignored.
        """
        try:
            sim_ns = decode_int64(raw)
        except ValueError:
            self._engine.get_logger().warning(f"ignoring a malformed {topics.RECORDER_ACK}")
            return
        if sim_ns > self.acked_ns:
            self.acked_ns = sim_ns
        self._try_advance()

    def _try_advance(self) -> None:
        engine = self._engine
        if not self._commanded or (self._wait_for_recorder and
                                   self.acked_ns < engine.sample_ns(engine.k)):
            return
        if not engine.started:
            engine.started = True
            self._resend.cancel()
        self._commanded = False
        engine.advance()

    def on_resend(self) -> None:
        """Send sample 0 once matched; re-send it to those who matched since."""
        engine = self._engine
        if engine.started:
            return
        now = time.monotonic()
        matched = engine.matched()
        if self._sent_zero_at is None:
            if not engine.ready(now, driver=True):
                return
            self._first_sent_at = now
        elif now - self._sent_zero_at < self._republish:
            return
        elif matched == self._matched_at_send:
            if now - (self._first_sent_at or now) < self.UNANSWERED_S:
                return  # everyone matched has sample 0: a slow answer is not a lost one
            self._first_sent_at = now
            engine.get_logger().warning(
                f"no command {self.UNANSWERED_S:.0f} s after sample 0: sending it again "
                "(a driver that answers both copies puts its commands one sample late)")
        self._sent_zero_at = now
        self._matched_at_send = matched
        engine.get_logger().debug(f"sending sample 0; {engine.debug_matching()}")
        engine.publish_sample(engine.output)


class RealtimePacing:
    """Realtime: one sample per Ts of wall time, holding the last command.

    Sample 0 goes out once the subscribers are there (and a driver, with
    ``wait_for_driver``), so the reference, the controller and the recorder all see it.
    With a driver the wall-clock timer starts only at the driver's first command (sample 0
    re-sent every ``_RESEND_S`` until then): a driver still loading its model has not
    answered, so no fixed start delay has to guess how long it takes. A command older
    than ``command_timeout`` hands the pump to the limp-home governor until a fresh one
    arrives.
    """

    _RESEND_S = 1.0

    def __init__(self, engine: EngineNode, command_timeout: float,
                 wait_for_driver: bool) -> None:
        self._engine = engine
        self._command_timeout = command_timeout
        self._wait_for_driver = wait_for_driver
        self.limp = LimpHome(LimpHomeConfig(sample_time=engine.plant.sample_time))
        self.stale_episodes = 0
        self.late = LateCommands()
        self._diagnostics = Diagnostics(engine, round(1.0 / engine.plant.sample_time))
        self.deadlines = TickDeadlines(engine.plant.sample_time)
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._sent_zero_at: float | None = None
        self._waiting = engine.create_timer(0.01, self.on_waiting, clock=self._steady)

    @property
    def overruns(self) -> int:
        """Ticks more than one period late (:class:`TickDeadlines`)."""
        return self.deadlines.overruns

    @property
    def tick_lateness(self) -> deque[float]:
        """Wall s each tick came after its deadline, the timer's own (:class:`TickDeadlines`)."""
        return self.deadlines.lateness

    def on_command(self, source_ns: int | None = None) -> None:
        """The first command starts the timer; later ones wait for the next tick."""
        engine = self._engine
        if not engine.started:
            if self._sent_zero_at is not None:  # the driver's answer to sample 0
                self.late.on_command(engine.k, source_ns)
                self._start(resend=False)
            return
        if self.late.on_command(engine.k, source_ns):
            engine.get_logger().warning(
                f"pump command late: sent during sample "
                f"{self.late.sample_of(source_ns or 0, engine.k)}, taken after its tick "
                f"({self.late.late} so far)", throttle_duration_sec=2.0)

    def on_waiting(self) -> None:
        """Send sample 0 once matched; start the timer (at once without a driver).

        Without ``wait_for_driver`` the engine starts without commands, holding its
        initial pump position.
        """
        engine = self._engine
        now = time.monotonic()
        if self._sent_zero_at is None:
            if not engine.ready(now, driver=self._wait_for_driver):
                return
            if self._wait_for_driver:  # the driver's first answer starts the clock
                self._sent_zero_at = now
                engine.publish_sample(engine.output)
                engine.get_logger().info("sample 0 sent: waiting for the driver's first command")
                return
            self._start(resend=True)
        elif now - self._sent_zero_at >= self._RESEND_S:
            self._sent_zero_at = now
            engine.publish_sample(engine.output)

    def _start(self, resend: bool) -> None:
        engine = self._engine
        self._waiting.cancel()
        engine.started = True
        ts = engine.plant.sample_time
        if resend:
            engine.publish_sample(engine.output)
        timer = engine.create_timer(ts, self.on_tick, clock=self._steady)
        self.deadlines.start(timer.time_until_next_call)  # the timer's own grid, from now
        engine.get_logger().info(f"realtime loop started: sample 0 sent, one every {ts} s")

    def on_tick(self) -> None:
        """Advance one sample per timer period, holding the last command.

        The lateness of each tick is kept (``tick_lateness``) for the realtime benchmark;
        a tick more than one period late counts as an overrun (:class:`TickDeadlines`).
        """
        engine = self._engine
        if self.deadlines.on_tick():
            engine.get_logger().warning(f"realtime overrun ({self.overruns} so far)",
                                        throttle_duration_sec=2.0)
        if not engine.finished:
            command = self._watchdog_command()
            self.late.on_tick()
            engine.apply(command)
        engine.advance()
        self._diagnostics.publish(engine.k, (self.late.late, self.late.unanswered,
                                             self.stale_episodes, self.overruns))

    def _watchdog_command(self) -> float:
        """The controller's command while fresh, else the limp-home governor's.

        Before the first command there is nothing to be stale: the engine holds its
        initial pump position, as it always did.
        """
        engine = self._engine
        if self._command_timeout <= 0.0 or engine.last_command_at is None:
            return engine.command
        age = time.monotonic() - engine.last_command_at
        log = engine.get_logger()
        if age <= self._command_timeout:
            if self.limp.engaged:
                self.limp.release()
                log.info(f"pump command back (episode {self.stale_episodes}): applying "
                         f"the controller's T = {engine.command:.3f} again")
            return engine.command
        self.late.forgive()  # a sample of the episode: the watchdog's, not unanswered
        if not self.limp.engaged:
            self.stale_episodes += 1
            held = self.limp.engage(engine.output.speed, engine.applied)
            log.warning(
                f"pump command stale ({age:.2f} s > command_timeout {self._command_timeout} "
                f"s): limp-home governor holds {held:.0f} rpm "
                f"(stale episode {self.stale_episodes})")
        return self.limp.step(engine.output.speed, engine.output.intake_pressure)


class Diagnostics:
    """The realtime engine's counters on /engine/diagnostics/* (std_msgs/Int64 each).

    Cumulative counts, sent whenever one changes and every ``every`` samples (1 s of
    engine time) besides, so a subscriber that joins late, ``ros2 topic echo`` or a bag
    (the recorder records everything under /engine/) sees them within a second.
    """

    TOPICS = topics.ENGINE_DIAGNOSTICS

    def __init__(self, engine: Node, every: int) -> None:
        self._pubs = [engine.create_publisher(Int64, t, SAMPLE_QOS) for t in self.TOPICS]
        self._every = max(1, every)
        self._sent: tuple[int, ...] | None = None

    def publish(self, k: int, counts: tuple[int, ...]) -> None:
        """Send the counts at sample ``k`` if they changed or a period has passed."""
        if counts == self._sent and k % self._every:
            return
        self._sent = counts
        for pub, value in zip(self._pubs, counts, strict=True):
            pub.publish(Int64(data=value))


def _values(out: PlantOutput) -> tuple[float, ...]:
    by_name = out.as_dict()
    return tuple(by_name[topics.SIGNAL_OF_TOPIC[t]] for t in topics.ENGINE_OUTPUTS)


def main(args: list[str] | None = None) -> None:
    """``ros2 run diesel_ros engine``: the plant, in lockstep or realtime."""
    sys.exit(run_node(EngineNode, args))


if __name__ == "__main__":
    main()
