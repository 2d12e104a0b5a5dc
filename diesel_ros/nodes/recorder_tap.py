"""In-process recording: a publisher hands the recorder each message as it publishes it.

Why: when the recorder shares its process with the nodes it records (``diesel-ros
record``: engine, excitation and recorder on one executor), reading their topics through
DDS costs more than the loop itself: a delivery to each of the recorder's readers in the
publisher's ``publish``, a take per message and an empty take per reader in the
recorder, and a per-sample acknowledgment round trip so that the engine never outruns
the bag (docs/BENCHMARKS.md, "Notes on the recording figure"). A tapped publisher
instead serializes the message once, publishes those bytes (``publish_raw``: no second
serialization), and hands the same bytes to the recorder, which writes them at once at
the sim time of the newest /clock tapped before them: the publication-stamp rule of
:mod:`diesel_ros.bag.stamp`, exact here because the order of ``publish`` calls on one
thread *is* the publication order. Nothing is held, so nothing can be lost and no
acknowledgment is needed: the engine cannot publish sample k+1 before the bag holds k.

Only publishers of this process are tapped (:meth:`diesel_ros.system.session.LocalSession.tap`
assembles it); the recorder stops reading a tapped topic from DDS, so a publisher of
the same topic in another process would not be recorded.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from rclpy.publisher import Publisher
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64

from diesel_ros.bag.cdr import encode_clock, encode_float64

__all__ = ["message_type_name", "serialized", "tap_publisher"]

#: What a tapped publisher hands on: the serialized message.
TapSink = Callable[[bytes], None]


def serialized(msg: Any) -> bytes:
    """The CDR bytes rclpy would publish for ``msg``, built without rclpy where it can be.

    ``rclpy.serialization.serialize_message`` costs about 6 us a message here; the
    fixed-size messages of the loop (Float64, Clock) are one ``struct`` pack
    (:mod:`diesel_ros.bag.cdr`, tested against rclpy's bytes).
    """
    kind = type(msg)
    if kind is bytes:
        return msg  # type: ignore[no-any-return]
    if kind is Float64:
        return encode_float64(msg.data)
    if kind is Clock:
        return encode_clock(msg.clock.sec * 1_000_000_000 + msg.clock.nanosec)
    return serialize_message(msg)


def message_type_name(msg_class: type) -> str:
    """``std_msgs/msg/Float64`` for the class ``std_msgs.msg.Float64`` (how bags name it)."""
    package = msg_class.__module__.split(".")[0]
    return f"{package}/msg/{msg_class.__name__}"


def tap_publisher(publisher: Publisher[Any], sink: TapSink) -> None:
    """Make ``publisher.publish(msg)`` hand ``sink`` the serialized bytes, then publish them.

    The sink goes first: a tapped /clock moves the recorder's sim time on before any
    subscriber can answer it. The instance's ``publish`` is replaced (the class and other
    publishers are left alone); a message of the wrong type still raises ``TypeError``
    before anything is recorded or sent.
    """
    publish = publisher.publish
    msg_type = publisher.msg_type

    def tapped(msg: Any) -> None:
        if not isinstance(msg, (msg_type, bytes)):
            raise TypeError(f"Expected {msg_type}, got {type(msg)}")
        raw = serialized(msg)
        sink(raw)
        publish(raw)

    publisher.publish = tapped  # type: ignore[method-assign]
