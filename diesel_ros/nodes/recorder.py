"""recorder: record topics into a rosbag2 MCAP bag, each message logged at its sample's sim time.

Reads the known sample topics and every topic discovered under the configured prefixes
raw (no decode on the hot path) and hands the CDR bytes to
:class:`diesel_ros.bag.BagWriter`. Log times come from a PublicationStamper
(``stamp:=publication``, the default: the /clock value when each message was sent, exact
however far the recorder lags). By default (``batch_take``) the topics are read on DDS
readers no executor waits on and taken a sample at a time when /clock arrives
(:mod:`diesel_ros.nodes.recorder_take`), which gives the message info the stamper needs
on the EventsExecutor too. ``stamp:=reception`` keeps the
per-message callbacks of before: each message takes the sim time of the newest /clock
received (:class:`diesel_ros.lockstep.ArrivalSamples`). Either can acknowledge each
complete sample on /recorder/ack for a lockstep engine (docs/BENCHMARKS.md, "lockstep
recorded", for what that costs).
Received and lost counts go to ``~/received`` and ``~/lost``. Publishers in the
recorder's own process can hand it their messages directly instead (:meth:`Recorder.tap`,
:mod:`diesel_ros.nodes.recorder_tap`): what ``diesel-ros record`` does.
"""

from __future__ import annotations

import importlib
import sys
import time
from collections.abc import Callable
from functools import partial
from typing import Any

from rclpy._rclpy_pybind11 import RCLError
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import QoSMessageLostInfo, SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import Int64

from diesel_ros.bag import BagError, BagWriter, Qos, qos_yaml
from diesel_ros.bag.cdr import decode_clock, encode_int64
from diesel_ros.bag.metadata import LOST_KEY, UNPLACED_KEY
from diesel_ros.bag.stamp import PublicationStamper
from diesel_ros.lockstep import ArrivalSamples, SampleAck
from diesel_ros.nodes.options import Compression, LogStamp
from diesel_ros.nodes.parameters import (
    ParameterError,
    declare_bool,
    declare_choice,
    declare_float,
    declare_int,
    declare_str,
    declare_str_list,
)
from diesel_ros.nodes.qos import SAMPLE_QOS
from diesel_ros.nodes.recorder_take import SampleReaders, Stamped, Taken
from diesel_ros.nodes.runtime import run_node
from diesel_ros.topics import CLOCK, ENGINE_OUTPUTS, RECORDER_ACK, SIGNAL_OF_TOPIC

PREFIXES = ("/engine/", "/reference/", "/controller/")
FLOAT64 = "std_msgs/msg/Float64"
RELIABLE, BEST_EFFORT = ReliabilityPolicy.RELIABLE, ReliabilityPolicy.BEST_EFFORT


class Recorder(Node):
    """Record topics to a bag; :meth:`close` (also called on shutdown) finishes the bag."""

    def __init__(self, **kwargs: Any) -> None:
        # The recorder keeps sim time itself, from the /clock it records: rclpy's time
        # source would deserialize every /clock once more in a callback of its own.
        overrides = [Parameter("use_sim_time", Parameter.Type.BOOL, False),
                     *kwargs.pop("parameter_overrides", [])]
        super().__init__("recorder", parameter_overrides=overrides, **kwargs)
        output = declare_str(self, "output", "", "bag directory to create ('': rosbag2_<date>)")
        self._topics = declare_str_list(self, "topics", list(SIGNAL_OF_TOPIC), "always recorded")
        self._prefixes = tuple(
            declare_str_list(self, "prefixes", PREFIXES, "also record discovered topics under")
        )
        scan = declare_float(self, "discovery_period", 0.5, 0.0, 60.0, "wall s per scan (0: off)")
        stats = declare_float(self, "stats_period", 1.0, 0.01, 3600.0, "wall s per ~/received")
        self._depth = declare_int(self, "queue_depth", 1000, 1, 1_000_000, "subscription depth")
        self._stamp = declare_choice(self, "stamp", LogStamp.PUBLICATION, "log time source")
        compression = declare_choice(self, "compression", Compression.ZSTD, "chunk compression")
        chunk_size = declare_int(self, "chunk_size", 1 << 20, 4096, 1 << 30, "bytes per chunk")
        interval = declare_float(self, "chunk_interval", 10.0, 0.0, 1e6, "sim s per chunk")
        ts = declare_float(self, "sample_time", 0.0, 0.0, 3600.0, "Ts in s (0: infer)")
        fsync = declare_bool(self, "fsync", False, "fsync each chunk (survives power loss)")
        open_fraction = declare_float(self, "max_open_fraction", 0.005, 0.0, 1.0,
                                      "most of the messages written a kill may lose (1: off)")
        min_open = declare_int(self, "min_open_messages", 7, 0, 1_000_000,
                               "messages a kill may lose whatever the fraction (7: one sample)")
        acknowledge = declare_bool(self, "acknowledge", False,
                                   "publish /recorder/ack per complete sample (lockstep)")
        batch = declare_bool(self, "batch_take", True,
                             "stamp publication: take each sample's messages at its /clock "
                             "from readers no executor waits on (False: one callback each)")
        retry = declare_float(self, "take_retry", 0.0002, 1e-5, 1.0,
                              "wall s between polls while a sample lacks a message")
        ack_topics = declare_str_list(self, "ack_topics", list(ENGINE_OUTPUTS),
                                      "topics a sample needs before it is acknowledged")
        try:
            self._writer = BagWriter(
                output or time.strftime("rosbag2_%Y_%m_%d-%H_%M_%S"),
                compression=compression.value,
                chunk_size=chunk_size,
                chunk_interval_ns=round(interval * 1e9),
                sample_time_ns=round(ts * 1e9) or None,
                fsync=fsync,
                max_open_fraction=open_fraction if open_fraction < 1.0 else None,
                min_open_messages=min_open,
            )
        except BagError as exc:
            raise ParameterError(f"parameter 'output': {exc}") from exc
        self._types: dict[str, str] = {}  # topic -> type, for every topic considered
        self._ids: dict[str, int | None] = {}  # topic -> connection id (None: not recordable)
        self._last_seq: dict[tuple[str, bytes], int] = {}
        self.received = 0
        self.lost = 0
        self._closed = False
        self._sim_ns = 0  # the newest /clock: what a sim-time clock would read (0 before)
        # Keyed by connection id: its sink is the writer itself.
        self._stamper: PublicationStamper[int] = PublicationStamper(self._writer.write,
                                                                    self._now_ns)
        if acknowledge and (missing := sorted(set(ack_topics) - set(self._topics))):
            raise ParameterError(f"ack_topics {missing} are not in 'topics'")
        self._ack: SampleAck | None = None
        publish_ack = self._ack_publisher() if acknowledge else None
        self._acknowledge = acknowledge
        # Reception stamps: held repeats only under the ack, which promises a next /clock.
        self._arrival = ArrivalSamples(self._write, self._now_ns, publish_ack,
                                       ack_topics if acknowledge else (),
                                       hold_repeats=acknowledge)
        steady = Clock(clock_type=ClockType.STEADY_TIME)  # sim time may stand still
        # Topics answering a sample from other nodes wake the recorder; the engine's
        # outputs, published with /clock, are in the readers by then (recorder_take.py).
        self._wake = {CLOCK, *ack_topics} - set(ENGINE_OUTPUTS) if acknowledge else {CLOCK}
        self._ack_topics = set(ack_topics) if acknowledge else set()
        if self._stamp is LogStamp.PUBLICATION and publish_ack is not None:
            self._ack = SampleAck(publish_ack, ack_topics)
        self._readers = self._clock_input(batch, retry, steady)
        self._received_pub = self.create_publisher(Int64, "~/received", 10)
        self._lost_pub = self.create_publisher(Int64, "~/lost", 10)
        self.create_timer(stats, self._publish_counts, clock=steady)
        for topic in self._topics:
            if topic in SIGNAL_OF_TOPIC:
                self._subscribe(topic, FLOAT64, RELIABLE)
        if scan > 0:
            self.create_timer(scan, self._discover, clock=steady)
        self._discover()
        self.get_logger().info(f"started: recording to {self._writer.path} (stamp {self._stamp})")

    def tap(self, topic: str, msgtype: str) -> Callable[[bytes], None] | None:
        """The sink for an in-process publisher of ``topic``, or None if it is not recorded.

        :mod:`diesel_ros.nodes.recorder_tap` (assembled by ``LocalSession.tap``): /clock's
        sink moves the sim time on; any other recorded topic's sink writes each message at
        once at that sim time (its publication stamp: one thread, publication order). The
        topic is no longer read from DDS. Only for the default DDS route (publication
        stamps, ``batch_take``) and without ``acknowledge``: a tapped sample is in the bag
        before the next ``publish`` returns, so there is nothing to wait for.
        """
        if self._readers is None or self._acknowledge:
            raise ParameterError("tap: only a recorder with batch_take, publication stamps "
                                 "and no acknowledge takes in-process publishers")
        if topic == CLOCK:
            self._readers.remove(CLOCK)
            stamper = self._stamper

            def on_clock(raw: bytes) -> None:
                # Wall time before the DDS write: what DDS-read topics are stamped against.
                sim_ns = self._sim_ns = decode_clock(raw)
                stamper.clock(time.time_ns(), sim_ns)
            return on_clock
        if not (topic in self._topics or topic.startswith(self._prefixes)):
            return None
        self._readers.remove(topic)
        self._types[topic] = msgtype
        write = self._write

        def on_message(raw: bytes) -> None:
            self.received += 1
            write(topic, self._sim_ns, raw)
        return on_message

    def _ack_publisher(self) -> Callable[[int], None]:
        ack_pub = self.create_publisher(Int64, RECORDER_ACK, SAMPLE_QOS)

        def send_ack(ns: int) -> None:  # serialized here: no message object per sample
            ack_pub.publish(encode_int64(ns))
        return send_ack

    def _clock_input(self, batch: bool, retry: float, steady: Clock) -> SampleReaders | None:
        """Subscribe to /clock; with ``batch``, the executor-free readers /clock drains."""
        if self._stamp is LogStamp.RECEPTION:
            self.create_subscription(ClockMsg, CLOCK, self._on_clock_received,
                                     self._qos(RELIABLE), raw=True)
            return None
        if not batch:
            self.create_subscription(ClockMsg, CLOCK, self._on_clock, self._qos(RELIABLE), raw=True)
            return None
        ack = self._ack
        readers = SampleReaders(self, self._on_taken, lambda: () if ack is None else ack.missing,
                                lambda callback: self.create_timer(retry, callback, clock=steady))
        readers.add(CLOCK, ClockMsg, self._qos(RELIABLE), wake=True)
        # Off the ack's path: what no /clock wakes (a recording without a clock).
        self.create_timer(0.02, readers.drain, clock=steady)
        return readers

    def _qos(self, reliability: ReliabilityPolicy) -> QoSProfile:
        return QoSProfile(
            history=HistoryPolicy.KEEP_LAST, depth=self._depth, reliability=reliability
        )

    def _discover(self) -> None:
        try:
            graph = self.get_topic_names_and_types()
        except RCLError:
            if self.context.ok():
                raise
            return  # shutting down
        for topic, types in graph:
            if topic not in self._types and (
                topic in self._topics or topic.startswith(self._prefixes)
            ):
                offers = self.get_publishers_info_by_topic(topic)
                reliable = all(p.qos_profile.reliability == RELIABLE for p in offers)
                self._subscribe(topic, types[0], RELIABLE if reliable else BEST_EFFORT)

    def _subscribe(self, topic: str, msgtype: str, reliability: ReliabilityPolicy) -> None:
        self._types[topic] = msgtype
        try:
            pkg, _, name = msgtype.split("/")
            msg_class = getattr(importlib.import_module(f"{pkg}.msg"), name)
        except (ValueError, ImportError, AttributeError):
            self.get_logger().warning(f"not recording {topic}: type {msgtype} is not installed")
            return
        # Only the message-lost event: each event handler is one more entity in every
        # wait of a SingleThreadedExecutor, and the defaults add five per subscription.
        events = SubscriptionEventCallbacks(
            message_lost=partial(self._on_lost, topic), use_default_callbacks=False
        )
        if self._readers is not None:
            self._readers.add(topic, msg_class, self._qos(reliability), events,
                              wake=topic in self._wake, wake_if_remote=topic in self._ack_topics)
            return
        # Closures, not functools.partial: rclpy inspects the callback on every message,
        # and a partial costs several microseconds more there.
        if self._stamp is LogStamp.PUBLICATION:
            def callback(raw: bytes, info: dict[str, Any]) -> None:
                self._on_message(topic, raw, info)
        else:
            arrival = self._arrival

            def callback(raw: bytes) -> None:
                self.received += 1
                arrival.message(topic, raw)
        self.create_subscription(
            msg_class, topic, callback, self._qos(reliability), raw=True, event_callbacks=events
        )

    def _on_clock(self, raw: bytes, info: dict[str, Any]) -> None:
        sim_ns = self._sim_ns = decode_clock(raw)
        self._stamper.clock(info["source_timestamp"], sim_ns)
        if self._ack is not None:
            self._ack.clock(info["source_timestamp"], sim_ns)

    def _on_taken(self, clocks: list[Taken], messages: list[Stamped]) -> None:
        for _topic, raw, info in clocks:
            self._on_clock(raw, info)
        if messages:
            self._on_messages(messages)

    def _on_message(self, topic: str, raw: bytes, info: dict[str, Any]) -> None:
        self._on_messages([(info["source_timestamp"], topic, raw, info)])

    def _on_messages(self, messages: list[Stamped]) -> None:
        """Check sequence numbers, acknowledge, then stamp and write (the hot path).

        One loop over the drain and one stamper call for all of it: per message a few
        dict lookups, no call chain. The ack may go out before the sample is stamped: it
        says the recorder holds the messages, as it did before, when the sample's outputs
        waited in the stamper for the next /clock.
        """
        self.received += len(messages)
        last_seq, ids, ack = self._last_seq, self._ids, self._ack
        stamped: list[tuple[int, int, bytes]] = []
        for source, topic, raw, info in messages:
            seq = info["publication_sequence_number"]
            if seq is not None:
                gid = info.get("publisher_gid")
                key = (topic, gid["data"] if gid else b"")
                last = last_seq.get(key)
                if last is not None and seq > last + 1:
                    self._count_lost(topic, seq - last - 1, "publication sequence gap")
                last_seq[key] = seq
            cid = ids.get(topic, -1)
            if cid == -1:
                cid = ids[topic] = self._add_connection(topic)
            if cid is not None:
                stamped.append((source, cid, raw))
            if ack is not None:
                ack.message(topic, source)
        self._stamper.messages(stamped)

    def _on_clock_received(self, raw: bytes) -> None:
        sim_ns = self._sim_ns = decode_clock(raw)
        self._arrival.clock(sim_ns)

    def _on_lost(self, topic: str, info: QoSMessageLostInfo) -> None:
        self._count_lost(topic, info.total_count_change, "reported lost by DDS")

    def _count_lost(self, topic: str, count: int, why: str) -> None:
        self.lost += count
        self.get_logger().warning(f"{topic}: {count} message(s) lost ({why}); {self.lost} in all")

    def _now_ns(self) -> int:
        """Sim time as a sim-time node clock would give it: the newest /clock, else 0."""
        return self._sim_ns

    def _write(self, topic: str, log_time_ns: int, raw: bytes) -> None:
        cid = self._ids.get(topic, -1)
        if cid == -1:
            cid = self._ids[topic] = self._add_connection(topic)
        if cid is not None:
            self._writer.write(cid, log_time_ns, raw)

    def _add_connection(self, topic: str) -> int | None:
        """Register a topic at its first message, when its publishers' offers are known."""
        offers = self.get_publishers_info_by_topic(topic)
        try:
            cid = self._writer.add_connection(
                topic, self._types[topic], qos_yaml([_offered(p.qos_profile) for p in offers])
            )
        except BagError as exc:
            self.get_logger().error(f"not recording {topic}: {exc}")
            return None
        if any(str(p.topic_type_hash) != self._writer.type_hash(cid) for p in offers):
            self.get_logger().warning(f"{topic}: a publisher's type hash differs from the bag's")
        return cid

    def _publish_counts(self) -> None:
        try:
            self._received_pub.publish(Int64(data=self.received))
            self._lost_pub.publish(Int64(data=self.lost))
        except RCLError:
            if self.context.ok():
                raise  # a signal may shut the context down mid-callback: only then quiet

    def close(self) -> None:
        """Stamp what is still held, write the summary and metadata.yaml (idempotent)."""
        if self._closed:
            return
        self._closed = True
        if self._readers is not None:
            try:
                self._readers.take_all()  # what arrived after the last wake
            except RCLError:
                self.get_logger().warning("could not take the last messages: context gone")
        self._stamper.flush()
        self._arrival.flush()
        if self._stamper.unplaced:
            self.get_logger().warning(
                f"{self._stamper.unplaced} message(s) sent before the first /clock not recorded"
            )
        self._writer.set_custom_data(LOST_KEY, str(self.lost))
        self._writer.set_custom_data(UNPLACED_KEY, str(self._stamper.unplaced))
        self._writer.close()
        self.get_logger().info(
            f"closed {self._writer.path}: {self._writer.message_count} messages, "
            f"{self.lost} lost"
        )

    def destroy_node(self) -> None:
        """Close the bag before the node goes: destroying never loses what was received."""
        self.close()
        if self._readers is not None:
            self._readers.destroy()
        super().destroy_node()


def _offered(qos: QoSProfile) -> Qos:
    """An rclpy QoS profile in the bag's terms (rosbag2 stores what publishers offer)."""
    return Qos(
        history=qos.history.name.lower(),
        depth=qos.depth,
        reliability=qos.reliability.name.lower(),
        durability=qos.durability.name.lower(),
        liveliness=qos.liveliness.name.lower(),
        deadline_ns=qos.deadline.nanoseconds,
        lifespan_ns=qos.lifespan.nanoseconds,
        liveliness_lease_duration_ns=qos.liveliness_lease_duration.nanoseconds,
        avoid_ros_namespace_conventions=qos.avoid_ros_namespace_conventions,
    )


def main(args: list[str] | None = None) -> None:
    """``ros2 run diesel_ros recorder``: the bag is closed on every kind of stop."""
    sys.exit(run_node(Recorder, args, finalize=lambda node: node.close()))


if __name__ == "__main__":
    main()
