"""The ROS-free pieces of the lockstep protocol (docs/INTERFACE.md, "Lockstep protocol").

:class:`SampleAck` is how a recorder says "I hold every message of sample k": a lockstep
engine with ``wait_for_recorder`` sends sample k+1 only after that acknowledgment, so it
is never more than one sample ahead of the recorder and no DDS history overflows, however
slow the disk. It is plain bookkeeping over source timestamps, so it lives here, outside
ROS, and is tested without it; the recorder node feeds it and publishes what it acks.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable

__all__ = ["ArrivalSamples", "SampleAck"]

_NONE: frozenset[str] = frozenset()


class SampleAck:
    """Acknowledges each engine sample once all of its messages have been received.

    Membership is decided by source times: the engine publishes /clock k before the
    outputs of k and nothing of k+1 before the ack, so a message sent at or after /clock
    k's source time is of sample k, whatever order the executor serves the subscriptions
    in (and repeats of sample 0 before the loop starts are harmless). The same holds for
    what other nodes send in answer to sample k (its command, its reference previews):
    with them in ``topics`` the engine waits until the bag holds the whole sample.

    ``publish(sim_ns)`` is called once per acknowledged sample, with its sim time.
    """

    def __init__(self, publish: Callable[[int], None], topics: Iterable[str]) -> None:
        self._publish = publish
        self._latest: dict[str, int] = dict.fromkeys(topics, -1)
        # Topics with nothing at or after the newest /clock yet: kept as a set, so that a
        # message costs a set lookup, not a scan of every topic (it is on each message's path).
        self._missing = set(self._latest)
        self._clock_source = -1
        self._clock_sim = -1
        self.acked = -1  #: sim ns of the newest acknowledged sample (-1: none yet)

    def clock(self, source_ns: int, sim_ns: int) -> None:
        """A /clock arrived: the messages that follow belong to ``sim_ns``."""
        if source_ns >= self._clock_source:
            self._clock_source, self._clock_sim = source_ns, sim_ns
            self._missing = {t for t, s in self._latest.items() if s < source_ns}
            self._check()

    @property
    def pending(self) -> bool:
        """Whether the newest /clock's sample still waits for an acknowledged message."""
        return self._clock_sim > self.acked

    @property
    def missing(self) -> frozenset[str]:
        """The topics the newest /clock's sample still waits for (empty once acked)."""
        return frozenset(self._missing) if self._clock_sim > self.acked else _NONE

    def message(self, topic: str, source_ns: int) -> None:
        """A message of ``topic`` arrived (topics not acknowledged are ignored)."""
        latest = self._latest.get(topic)
        if latest is not None and source_ns > latest:
            self._latest[topic] = source_ns
            if source_ns >= self._clock_source and topic in self._missing:
                self._missing.discard(topic)
                self._check()

    def _check(self) -> None:
        if not self._missing and self._clock_sim > self.acked:
            self.acked = self._clock_sim
            self._publish(self._clock_sim)


class ArrivalSamples:
    """Stamps and acknowledges by order of arrival, for executors without source times.

    rclpy's EventsExecutor hands a callback the message alone, so :class:`SampleAck`'s
    source-time rule cannot run there. In lockstep with the acknowledgment it need not:
    the engine sends nothing of sample k+1 before the ack of k, so every message that
    arrives after /clock k is of sample k and is stamped ``sim_ns`` of that /clock. The
    one reordering left is a message of k+1 overtaking /clock k+1 on its way in; every
    diesel_ros topic carries one message per sample, so a second message of a topic
    within one sample is such an early one, and it is held until the next /clock stamps
    it (``hold_repeats``; off for runs that are not paced by the ack, where nothing
    promises a next /clock).

    ``write(topic, sim_ns, data)`` receives every placed message once; ``publish(sim_ns)``
    (when given) is called once per sample whose ``topics`` have all arrived. Messages
    that arrive before the first /clock go to ``write`` with ``fallback()`` as their
    time, the node's clock, as an unstamped recording would have it.
    """

    def __init__(
        self,
        write: Callable[[str, int, bytes], None],
        fallback: Callable[[], int],
        publish: Callable[[int], None] | None = None,
        topics: Iterable[str] = (),
        *,
        hold_repeats: bool = True,
    ) -> None:
        self._write = write
        self._fallback = fallback
        self._publish = publish
        self._ack_topics = frozenset(topics)
        self._missing = set(self._ack_topics)
        self._seen: set[str] = set()
        self._held: list[tuple[str, bytes]] = []
        self._hold = hold_repeats
        self.sim_ns = -1  #: sim ns of the newest /clock (-1: none yet)
        self.acked = -1  #: sim ns of the newest acknowledged sample (-1: none yet)

    @property
    def held(self) -> int:
        """Messages waiting for the next /clock (early messages of the next sample)."""
        return len(self._held)

    def clock(self, sim_ns: int) -> None:
        """A /clock arrived: what follows is of ``sim_ns`` (an older /clock is ignored).

        The same /clock again (the engine re-sending sample 0 until its driver answers)
        starts the sample over, so its repeated outputs are stamped, not held.
        """
        if sim_ns < self.sim_ns:
            return
        self.sim_ns = sim_ns
        self._seen.clear()
        self._missing = set(self._ack_topics)
        held, self._held = self._held, []
        for topic, data in held:
            self.message(topic, data)
        self._check()

    def message(self, topic: str, data: bytes) -> None:
        """A message of ``topic`` arrived: write it at its sample's time, or hold it."""
        if self.sim_ns < 0:
            self._write(topic, self._fallback(), data)
            return
        if topic in self._seen:
            if self._hold:
                self._held.append((topic, data))
                return
        else:
            self._seen.add(topic)
        self._write(topic, self.sim_ns, data)
        if topic in self._missing:
            self._missing.discard(topic)
            self._check()

    def flush(self) -> None:
        """At the end: write what is held at the newest /clock (no later one will come)."""
        held, self._held = self._held, []
        for topic, data in held:
            self._write(topic, self.sim_ns, data)

    def _check(self) -> None:
        if not self._missing and self.sim_ns > self.acked and self._publish is not None:
            self.acked = self.sim_ns
            self._publish(self.sim_ns)
