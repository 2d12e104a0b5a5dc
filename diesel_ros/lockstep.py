"""The ROS-free pieces of the lockstep protocol (docs/INTERFACE.md, "Lockstep protocol").

:class:`SampleAck` is how a recorder says "I hold every message of sample k": a lockstep
engine with ``wait_for_recorder`` sends sample k+1 only after that acknowledgment, so it
is never more than one sample ahead of the recorder and no DDS history overflows, however
slow the disk. It is plain bookkeeping over source timestamps, so it lives here, outside
ROS, and is tested without it; the recorder node feeds it and publishes what it acks.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable

__all__ = ["SampleAck"]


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
        self._clock_source = -1
        self._clock_sim = -1
        self.acked = -1  #: sim ns of the newest acknowledged sample (-1: none yet)

    def clock(self, source_ns: int, sim_ns: int) -> None:
        """A /clock arrived: the messages that follow belong to ``sim_ns``."""
        if source_ns >= self._clock_source:
            self._clock_source, self._clock_sim = source_ns, sim_ns
            self._check()

    def message(self, topic: str, source_ns: int) -> None:
        """A message of ``topic`` arrived (topics not acknowledged are ignored)."""
        if topic in self._latest and source_ns > self._latest[topic]:
            self._latest[topic] = source_ns
            self._check()

    def _check(self) -> None:
        if self._clock_sim <= self.acked:
            return
        if all(s >= self._clock_source for s in self._latest.values()):
            self.acked = self._clock_sim
            self._publish(self._clock_sim)
