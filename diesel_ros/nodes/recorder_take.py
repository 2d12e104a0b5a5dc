"""The recorder's DDS readers that no executor waits on: a sample's messages in one go.

Why: each message an executor serves is one executor turn, and a lockstep sample is
/clock, five engine outputs, the command and the applied command: eight turns a sample
for the recorder, and the EventsExecutor hands a callback no message info, so no
publication stamps there. Here every recorded topic has a reader the executor does not
know about; the recorder takes all that is queued in them (message info included, so
publication stamps are exact on the EventsExecutor too) when a *wake* subscription
fires. The wake topics are /clock and the acknowledged topics that other nodes send in
answer to a sample (the command, the references): the engine publishes its outputs
right after /clock from the same callback, and within one process FastDDS hands them to
the readers before ``publish`` returns, so they are there when /clock's callback runs.
What it saves, beside the per-message path (``batch_take:=false``) and the cost of the
acknowledgment alone: docs/BENCHMARKS.md, "lockstep recorded" (the turns turned out to
be the smaller part; the per-message stamping and writing in Python is the larger).

Where they are not (the engine in another process), :meth:`SampleReaders.drain` finds
the sample lacking a topic that no wake brings; the recorder then polls on a short
timer, and the first time that happens it makes every acknowledged topic a wake topic,
the per-message pace of before, which never waits on a timer.
"""

from __future__ import annotations

from collections.abc import Callable, Collection, Iterable
from typing import Any

from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.subscription import Subscription
from rclpy.type_support import check_is_valid_msg_type

__all__ = ["SampleReaders", "Sink", "Stamped", "Taken"]

#: A /clock message taken: (topic, serialized message, message info).
Taken = tuple[str, bytes, dict[str, Any]]
#: Any other message taken: (source timestamp, topic, serialized message, message info).
Stamped = tuple[int, str, bytes, dict[str, Any]]
#: What one drain took: the /clock messages, then the others in publication order.
Sink = Callable[[list[Taken], list[Stamped]], None]


def _source(item: Stamped) -> int:
    return item[0]


def _never(_msg: object) -> None:  # pragma: no cover - an unwaited reader has no callback
    raise AssertionError("an executor served a reader it should not know about")


class SampleReaders:
    """Executor-free raw readers, drained by wake subscriptions and a retry timer.

    ``sink(clocks, messages)`` receives every message once, a drain's in one call (one
    Python call per drain, not per message: docs/BENCHMARKS.md, "lockstep recorded"):
    /clock's first, so a stamper by source time sees each sample's clock before its
    messages, then the others sorted by source timestamp.
    ``missing()`` gives, after a drain, the acknowledged topics the newest sample still
    lacks; when one of them is not a wake topic, a timer drains again every ``retry`` s
    (steady time) until none is (a wake topic's message drains by itself).
    """

    def __init__(
        self,
        node: Node,
        sink: Sink,
        missing: Callable[[], Collection[str]],
        retry_timer: Callable[[Callable[[], None]], Any],
    ) -> None:
        self._node = node
        self._sink = sink
        self._missing = missing
        self._clocks: list[tuple[str, Any, type]] = []  # (topic, rcl handle, msg class)
        self._readers: list[tuple[str, Any, type]] = []  # the same, of every other topic
        self._wrappers: list[Subscription[Any]] = []
        self._wakes: dict[str, Any] = {}
        self._late_wakes: list[tuple[str, type, QoSProfile]] = []
        self.retries = 0  #: drains that found a sample incomplete (0 within one process)
        self.taken = 0  #: messages taken
        self._retry = retry_timer(self._on_retry)
        self._retry.cancel()
        self._polling = False  # the retry timer runs (kept here: asking it is a C++ call)

    def add(
        self,
        topic: str,
        msg_class: type,
        qos: QoSProfile,
        events: SubscriptionEventCallbacks | None = None,
        *,
        wake: bool = False,
        wake_if_remote: bool = False,
    ) -> None:
        """Read ``topic``; ``wake``: a message on it drains every reader now.

        ``wake_if_remote``: becomes a wake topic once a drain found a sample incomplete.
        """
        node = self._node
        check_is_valid_msg_type(msg_class)  # loads its type support, as create_subscription
        with node.handle:
            handle: Any = _rclpy.Subscription(node.handle, msg_class, topic,
                                              qos.get_c_qos_profile(), None)
        # The rclpy wrapper builds the event handlers (message lost) the executor serves.
        wrapper = Subscription(handle, msg_class, topic, _never, node.default_callback_group,
                               qos, True, events or SubscriptionEventCallbacks(
                                   use_default_callbacks=False))
        for handler in wrapper.event_handlers:
            node.add_waitable(handler)
        self._wrappers.append(wrapper)
        entry = (topic, handle, msg_class)
        (self._clocks if msg_class.__name__ == "Clock" else self._readers).append(entry)
        if wake:
            self._add_wake(topic, msg_class, qos)
        elif wake_if_remote:
            self._late_wakes.append((topic, msg_class, qos))

    @property
    def wake_topics(self) -> tuple[str, ...]:
        """The topics whose messages start a drain."""
        return tuple(self._wakes)

    def _add_wake(self, topic: str, msg_class: type, qos: QoSProfile) -> None:
        if topic not in self._wakes:
            self._wakes[topic] = self._node.create_subscription(
                msg_class, topic, self._on_wake, qos, raw=True)

    def _on_wake(self, _raw: bytes) -> None:
        self.drain()

    def _on_retry(self) -> None:
        self.drain()

    def take_all(self) -> None:
        """Hand every queued message to the sink: /clock's first, then in publication order.

        The order matters when several samples queued up (a recorder that lags, or no
        ack): taken reader by reader, a bag's chunks would each span the whole backlog.
        """
        clocks: list[Taken] = []
        for topic, handle, msg_class in self._clocks:
            while (taken := handle.take_message(msg_class, True)) is not None:
                clocks.append((topic, *taken))
        batch: list[Stamped] = []
        for topic, handle, msg_class in self._readers:
            while (taken := handle.take_message(msg_class, True)) is not None:
                raw, info = taken
                batch.append((info["source_timestamp"], topic, raw, info))
        if not clocks and not batch:
            return
        self.taken += len(clocks) + len(batch)
        if len(batch) > 1:
            batch.sort(key=_source)
        self._sink(clocks, batch)

    def drain(self) -> None:
        """:meth:`take_all`, then poll on the retry timer while the sample is not whole."""
        self.take_all()
        missing = self._missing()
        if not missing or all(topic in self._wakes for topic in missing):
            if self._polling:
                self._polling = False
                self._retry.cancel()
            return
        self.retries += 1
        if self._late_wakes:  # the engine is elsewhere: wake on every acknowledged topic
            late, self._late_wakes = self._late_wakes, []
            for topic, msg_class, qos in late:
                self._add_wake(topic, msg_class, qos)
        if not self._polling:
            self._polling = True
            self._retry.reset()

    def remove(self, topic: str) -> None:
        """Stop reading ``topic`` (its reader, event handlers and wake subscription go)."""
        for entries in (self._clocks, self._readers):
            for entry in [e for e in entries if e[0] == topic]:
                entries.remove(entry)
        for wrapper in [w for w in self._wrappers if w.topic_name == topic]:
            for handler in wrapper.event_handlers:
                self._node.remove_waitable(handler)
            wrapper.destroy()
            self._wrappers.remove(wrapper)
        wake = self._wakes.pop(topic, None)
        if wake is not None:
            self._node.destroy_subscription(wake)
        self._late_wakes = [late for late in self._late_wakes if late[0] != topic]

    def destroy(self) -> None:
        """Destroy the readers and their event handlers (before the node goes)."""
        self._retry.cancel()
        for wrapper in self._wrappers:
            for handler in wrapper.event_handlers:
                self._node.remove_waitable(handler)
            wrapper.destroy()
        self._wrappers.clear()
        self._clocks.clear()
        self._readers.clear()

    def topics(self) -> Iterable[str]:
        """Every topic read."""
        return (topic for topic, _, _ in (*self._clocks, *self._readers))
