"""Stamping each message with the sim time at which it was published, not received.

The recorder's log time must be k*Ts for every message of sample k. Taking the node's
clock when a callback runs is not enough: a SingleThreadedExecutor serves ready
subscriptions in creation order, not arrival order, so when the recorder lags, /clock
for k+1 can be taken before the last message of sample k, which would then be logged one
sample late. Every DDS sample carries its writer's source timestamp (wall clock), and
/clock is published before the messages of its sample, so the sim time of a message is
the value of the last /clock published before it. Messages newer than the newest /clock
seen wait until the next /clock proves no later clock preceded them; then they are
released in publication order.
"""

from __future__ import annotations

from bisect import bisect_left, bisect_right
from collections.abc import Callable
from typing import Generic, TypeVar

K = TypeVar("K")

#: Clock samples kept to stamp late messages (far more than any subscription queue).
_HISTORY = 8192


def _source(item: tuple[int, object, bytes]) -> int:
    return item[0]


class PublicationStamper(Generic[K]):
    """Turns (source time, payload) streams into (sim time, payload), in publication order.

    ``sink(key, sim_ns, data)`` receives every message exactly once. Messages published
    before the first /clock this stamper saw cannot be placed and are counted in
    :attr:`unplaced` instead (the recording starts at the first /clock). While no /clock
    has arrived at all, messages are stamped with ``fallback()`` (the node's clock) once
    more than ``max_pending`` of them wait, or at :meth:`flush`.
    """

    def __init__(
        self,
        sink: Callable[[K, int, bytes], None],
        fallback: Callable[[], int],
        *,
        max_pending: int = 10_000,
    ) -> None:
        self._sink = sink
        self._fallback = fallback
        self._sources: list[int] = []
        self._sims: list[int] = []
        self._pending: list[tuple[int, K, bytes]] = []
        self._max_pending = max_pending
        self.unplaced = 0

    @property
    def has_clock(self) -> bool:
        """Whether any /clock sample has arrived yet."""
        return bool(self._sources)

    def clock(self, source_ns: int, sim_ns: int) -> None:
        """Record a /clock sample and release the messages it proves are stamped."""
        if self._sources and source_ns < self._sources[-1]:
            index = bisect_right(self._sources, source_ns)
            self._sources.insert(index, source_ns)
            self._sims.insert(index, sim_ns)
        else:
            self._sources.append(source_ns)
            self._sims.append(sim_ns)
        if len(self._sources) > 2 * _HISTORY:
            del self._sources[:_HISTORY], self._sims[:_HISTORY]
        if self._pending:
            self._release(source_ns)

    def message(self, key: K, source_ns: int, data: bytes) -> None:
        """Stamp a message now if its sample is known, else hold it for the next /clock."""
        if self._sources and source_ns < self._sources[-1]:
            self._emit(key, source_ns, data)
        else:
            self._pending.append((source_ns, key, data))
            if len(self._pending) > self._max_pending:
                self.flush()

    def messages(self, items: list[tuple[int, K, bytes]]) -> None:
        """:meth:`message` for each ``(source_ns, key, data)``, sorted by source time.

        The same rule in one loop: the recorder stamps a whole drain at once, and a
        message whose sample is known (the previous sample's command, say) costs one
        bisect and the sink, no method call of its own.
        """
        sources = self._sources
        if not sources:
            for source_ns, key, data in items:
                self.message(key, source_ns, data)
            return
        newest, sims, sink, pending = sources[-1], self._sims, self._sink, self._pending
        for item in items:
            source_ns = item[0]
            if source_ns < newest:
                index = bisect_right(sources, source_ns) - 1
                if index >= 0:
                    sink(item[1], sims[index], item[2])
                else:
                    self.unplaced += 1
            else:
                pending.append(item)
        if len(pending) > self._max_pending:
            self.flush()

    def flush(self) -> None:
        """Stamp every held message with the newest clock (at close, or if /clock stopped)."""
        self._release(None)

    def _release(self, before_ns: int | None) -> None:
        pending = self._pending
        if len(pending) > 1:
            pending.sort(key=_source)
        cut = len(pending) if before_ns is None else bisect_left(pending, before_ns, key=_source)
        if cut == len(pending):
            ready, self._pending = pending, []  # the usual case: the whole previous sample
        else:
            ready, self._pending = pending[:cut], pending[cut:]
        if not self._sources:
            for source_ns, key, data in ready:
                self._emit(key, source_ns, data)
            return
        sources, sims, sink = self._sources, self._sims, self._sink
        for source_ns, key, data in ready:  # _emit, inlined: once per message of a sample
            index = bisect_right(sources, source_ns) - 1
            if index >= 0:
                sink(key, sims[index], data)
            else:
                self.unplaced += 1

    def _emit(self, key: K, source_ns: int, data: bytes) -> None:
        index = bisect_right(self._sources, source_ns) - 1
        if index >= 0:
            self._sink(key, self._sims[index], data)
        elif self._sources:
            self.unplaced += 1
        else:
            self._sink(key, self._fallback(), data)
