"""Recording at the loop's pace, and recorder throughput against a bare mcap writer.

:func:`bench_lockstep_recording` is the figure users feel: a lossless lockstep recording
(what ``diesel-ros record`` runs: the recorder taps the publishers of its process) against
the same loop unrecorded, side by side, with the DDS route (a per-sample ack) beside it.

The recorder's figure is messages per second through the whole path in one process: a
source node publishes bursts of samples (/clock, then six Float64 topics, as the engine
does), the recorder takes them raw, stamps and writes them, and the burst ends when the
recorder has counted every message; a run that lost one raises instead of reporting a
figure, and whether every message landed on its k*Ts is read back and reported. The
reference is ``mcap.Writer`` alone writing the same serialized messages to a file; their
ratio is the figure. A third number, a do-nothing raw subscription in the recorder's
place, is what rclpy's executor allows before the recorder does any work (one callback
per message, where the recorder takes a whole burst at its first /clock). Measured with
the SingleThreadedExecutor and the EventsExecutor, publication stamps on both: the
recorder's own readers hand it the message info the EventsExecutor withholds.
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path
from typing import Any

from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter

from diesel_ros.bag.cdr import encode_clock, encode_float64
from diesel_ros.bag.errors import SampleError
from diesel_ros.bag.msgtypes import KNOWN_TYPES
from diesel_ros.bag.reader import iter_raw
from diesel_ros.bag.signals import read_signals
from diesel_ros.topics import ENGINE_OUTPUTS, PUMP_POSITION

TOPICS = (*ENGINE_OUTPUTS, PUMP_POSITION)
TS_NS = 100_000_000


#: The recorded variants of the lockstep loop, by key prefix: recorder parameters, or
#: None for the floor of the DDS route (an acknowledging node that records nothing).
_VARIANTS: dict[str, dict[str, object] | None] = {
    "recorded": {"tap": True},  # what ``diesel-ros record`` runs: in-process publishers
    "dds": {},  # read through DDS, a sample taken at its /clock, acknowledged (before)
    "per_message": {"batch_take": False},  # one executor callback per message, acknowledged
    "ack_only": None,
}


def bench_lockstep_recording(
    n_samples: int = 3000, rounds: int = 2, executors: tuple[str, ...] = ("events", "single")
) -> dict[str, float]:
    """Lockstep samples per second recorded losslessly next to the same loop unrecorded.

    What ``diesel-ros record`` runs (engine, APRBS excitation, and the recorder
    acknowledging each sample, so the engine never outruns the bag), against the same
    engine and excitation with no recorder, in one process on one executor. The loops
    alternate ``rounds`` times and each keeps its best round, so a busy spell of the
    shared machine hits all alike; the first 20 samples (start-up) are left out. A
    recorded run whose bag does not hold every sample on its k*Ts raises: a lossy rate
    is no figure. Beside the recorder as shipped (``recorded``): the recorder with one
    executor callback per message (``per_message``, the previous design; reception
    stamps on the EventsExecutor, which cannot hand a callback message info), and the
    floor (``ack_only``): a node that acknowledges each /clock and records nothing,
    what the lockstep acknowledgment alone costs. ``recorded`` is what ``diesel-ros
    record`` runs: the recorder takes the engine's and the excitation's messages from
    their ``publish`` calls (:mod:`diesel_ros.nodes.recorder_tap`), no DDS read and no
    acknowledgment; ``dds`` is the recorder reading them through DDS with the per-sample
    acknowledgment, as a recorder in another process must (what ``record`` ran before,
    the sample taken at its /clock). Keys: ``{ex}_{variant}_samples_per_s``
    and ``{ex}_{variant}_over_unrecorded`` per executor and variant,
    ``{ex}_unrecorded_samples_per_s``, ``{ex}_recorded_over_unrecorded`` (the figure),
    CPU microseconds per sample (``{ex}_{variant}_cpu_us``, all threads) and their ratio
    to the unrecorded loop's (``{ex}_{variant}_over_unrecorded_cpu``): less sensitive
    than the rates to what other processes do to a shared machine during the run (the
    rates' best rounds can fall in quiet and busy spells alike); ``samples`` and the
    load average.
    """
    out: dict[str, float] = {"samples": float(n_samples)}
    with tempfile.TemporaryDirectory(prefix="diesel_bench_") as tmp:
        for name in executors:
            best: dict[str, tuple[float, float]] = {}
            for r in range(rounds):
                for variant in ("unrecorded", *_VARIANTS):
                    bag = None if variant == "unrecorded" else Path(tmp) / f"{name}_{variant}_{r}"
                    params = _VARIANTS.get(variant, {})
                    if variant == "per_message" and name == "events":
                        params = {**(params or {}), "stamp": "reception"}
                    rate, cpu = _lockstep_rate(bag, name, n_samples, params)
                    if bag is not None and params is not None:
                        got = read_signals(bag).n_samples
                        if got != n_samples:
                            raise RuntimeError(
                                f"the {variant} loop kept {got} of {n_samples} samples")
                    old = best.get(variant, (0.0, float("inf")))
                    best[variant] = (max(old[0], rate), min(old[1], cpu))
            unrecorded = best["unrecorded"][0]
            for variant, (rate, cpu) in best.items():
                out[f"{name}_{variant}_samples_per_s"] = rate
                out[f"{name}_{variant}_cpu_us"] = cpu
                if variant != "unrecorded":
                    out[f"{name}_{variant}_over_unrecorded"] = rate / unrecorded
                    out[f"{name}_{variant}_over_unrecorded_cpu"] = best["unrecorded"][1] / cpu
    out["load_average_1min"] = os.getloadavg()[0]
    return out


def _lockstep_rate(
    bag: Path | None, executor: str, n_samples: int, params: dict[str, object] | None = None
) -> tuple[float, float]:
    """(samples/s, CPU us/sample) of one lockstep engine-excitation loop.

    ``bag`` None: unrecorded. Else recorded into ``bag`` by a recorder with ``params``
    (``tap``: in-process publishers, else through DDS with the acknowledgment), or,
    ``params`` None, paced by :func:`_ack_only` (nothing is written to ``bag``).
    """
    from diesel_ros.nodes.parameters import overrides
    from diesel_ros.nodes.recorder import Recorder
    from diesel_ros.system.record import add_recorded_loop
    from diesel_ros.system.session import LocalSession

    params = dict(params) if params is not None else None
    tap = bool(params.pop("tap", False)) if params is not None else False
    with LocalSession(executor) as session:
        recorder = None
        if bag is not None and params is not None:
            recorder = session.add(Recorder, parameter_overrides=overrides(**{
                "output": str(bag), "sample_time": TS_NS / 1e9, "discovery_period": 0.0,
                "acknowledge": not tap, "stamp": "publication", **params}))
        elif bag is not None:
            session.add_node(_ack_only(session.context))
        # The loop of diesel-ros record; unrecorded, it waits for the excitation alone.
        exc = add_recorded_loop(session, n_samples, tap=tap or bag is None,
                                sample_time=TS_NS / 1e9, executor=executor)
        if recorder is not None and tap:
            session.tap(recorder)
        session.spin_until(lambda: exc.k >= 20, 60.0, "loop start")
        k0, t0, c0 = exc.k, time.perf_counter(), time.process_time()
        session.spin_until(lambda: exc.k >= n_samples, 60.0 + n_samples * 0.05, "loop")
        done = exc.k - k0
        rate = done / (time.perf_counter() - t0)
        cpu = (time.process_time() - c0) / done * 1e6
        session.drain()
        if recorder is not None:
            recorder.close()
    return rate, cpu


def _ack_only(context: Any) -> Any:
    """The floor: acknowledge each /clock at once, record nothing (one callback a sample).

    It reads the recorder's topics as the recorder does, on readers no executor waits on
    (never taken: depth 1), so the engine sees its subscribers and DDS delivers to it.
    """
    from rclpy.node import Node
    from rclpy.qos import QoSProfile
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64, Int64

    from diesel_ros.bag.cdr import decode_clock, encode_int64
    from diesel_ros.nodes.qos import SAMPLE_QOS
    from diesel_ros.nodes.recorder_take import SampleReaders
    from diesel_ros.topics import RECORDER_ACK, SIGNAL_OF_TOPIC

    node = Node("bench_ack_only", context=context)
    ack = node.create_publisher(Int64, RECORDER_ACK, SAMPLE_QOS)
    node.create_subscription(Clock, "/clock", lambda raw: ack.publish(encode_int64(
        decode_clock(raw))), SAMPLE_QOS, raw=True)
    readers = SampleReaders(node, lambda *_: None, lambda: (),
                            lambda callback: node.create_timer(3600.0, callback))
    for topic in SIGNAL_OF_TOPIC:
        readers.add(topic, Float64, QoSProfile(depth=1, reliability=SAMPLE_QOS.reliability))
    return node


def bench_recorder(
    n_samples: int = 3000, burst: int = 100, executors: tuple[str, ...] = ("single", "events")
) -> dict[str, float]:
    """Messages per second through the recorder node next to a bare mcap writer.

    Returns, per executor (``single``, ``events``): ``{ex}_recorder_msgs_per_s``,
    ``{ex}_raw_subscription_msgs_per_s``, ``{ex}_ratio`` (recorder / bare mcap) and
    ``{ex}_stamps_exact`` (1.0 when every message landed on its k*Ts), plus
    ``bare_mcap_msgs_per_s`` and ``messages`` (per run; a run that loses one raises).
    """
    payloads = [[encode_float64(k + i / 10) for i in range(len(TOPICS))]
                for k in range(n_samples)]
    result: dict[str, float] = {"messages": float(n_samples * len(TOPICS))}
    with tempfile.TemporaryDirectory(prefix="diesel_bench_") as tmp:
        for name in executors:
            bag = Path(tmp) / f"rec_{name}"
            rate, exact = _through_ros(bag, name, payloads, burst, record=True)
            result[f"{name}_recorder_msgs_per_s"] = rate
            result[f"{name}_stamps_exact"] = float(exact)
            result[f"{name}_raw_subscription_msgs_per_s"] = _through_ros(
                Path(tmp), name, payloads, burst, record=False
            )[0]
        result["bare_mcap_msgs_per_s"] = _bare_mcap(Path(tmp) / "bare.mcap", payloads)
    for name in executors:
        recorder = result[f"{name}_recorder_msgs_per_s"]
        result[f"{name}_ratio"] = recorder / result["bare_mcap_msgs_per_s"]
    return result


def _bare_mcap(path: Path, payloads: list[list[bytes]]) -> float:
    """The reference: mcap's writer alone, same messages, same compression, to a file."""
    float64 = KNOWN_TYPES["std_msgs/msg/Float64"]
    start = time.perf_counter()
    with path.open("wb") as stream:
        writer = McapWriter(stream, chunk_size=1 << 20, compression=CompressionType.ZSTD)
        writer.start(profile="ros2")
        schema = writer.register_schema(float64.name, "ros2msg", float64.definition.encode())
        ids = [writer.register_channel(t, "cdr", schema) for t in TOPICS]
        for k, sample in enumerate(payloads):
            for cid, data in zip(ids, sample, strict=True):
                writer.add_message(cid, k * TS_NS, data, k * TS_NS)
        writer.finish()
    return len(payloads) * len(TOPICS) / (time.perf_counter() - start)


def _through_ros(
    out: Path, executor_name: str, payloads: list[list[bytes]], burst: int, *, record: bool
) -> tuple[float, bool]:
    """Publish every sample in bursts; messages per second and whether stamps were exact.

    Raises RuntimeError when the recorder lost a message: a lossy rate is no figure.
    """
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.experimental import EventsExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64

    from diesel_ros.nodes.qos import SAMPLE_QOS
    from diesel_ros.nodes.recorder import Recorder

    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        executor = (EventsExecutor if executor_name == "events" else SingleThreadedExecutor)(
            context=context
        )
        source = Node("bench_source", context=context)
        clock = source.create_publisher(Clock, "/clock", SAMPLE_QOS)
        pubs = [source.create_publisher(Float64, t, SAMPLE_QOS) for t in TOPICS]
        sink: Any
        if record:
            sink = Recorder(context=context, parameter_overrides=[
                Parameter("output", value=str(out)), Parameter("stamp", value="publication"),
                Parameter("discovery_period", value=0.0),
            ])
        else:
            sink = _counting_sink(context, TOPICS)
        executor.add_node(source)
        executor.add_node(sink)
        _spin_until(executor, lambda: all(p.get_subscription_count() for p in (clock, *pubs)))
        start = time.perf_counter()
        for first in range(0, len(payloads), burst):
            for k in range(first, min(first + burst, len(payloads))):
                clock.publish(encode_clock(k * TS_NS))
                for pub, data in zip(pubs, payloads[k], strict=True):
                    pub.publish(data)
            expected = min(first + burst, len(payloads)) * len(TOPICS)
            _spin_until(executor, lambda expected=expected: sink.received >= expected)
        if record:
            sink.close()
        elapsed = time.perf_counter() - start
        for node in (source, sink):
            executor.remove_node(node)
            node.destroy_node()
        executor.shutdown()
    finally:
        context.try_shutdown()
    rate = len(payloads) * len(TOPICS) / elapsed
    if not record:
        return rate, True
    counts = Counter(topic for topic, *_ in iter_raw(out))
    if sink.lost or set(counts.values()) != {len(payloads)} or len(counts) != len(TOPICS):
        raise RuntimeError(f"the recorder lost messages: {dict(counts)}, lost {sink.lost}")
    try:
        exact = read_signals(out).n_samples == len(payloads)
    except SampleError:
        exact = False
    return rate, exact


def _counting_sink(context: Any, topics: tuple[str, ...]) -> Any:
    """Raw subscriptions that only count: the executor's own cost, no recorder work."""
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64

    class CountingSink(Node):
        def __init__(self) -> None:
            super().__init__("bench_sink", context=context)
            self.received = 0
            qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
            for topic in topics:
                self.create_subscription(Float64, topic, self._count, qos, raw=True)
            # The recorder takes /clock too (to stamp), so the sink does as well.
            self.create_subscription(Clock, "/clock", self._ignore, qos, raw=True)

        def _count(self, _raw: bytes) -> None:
            self.received += 1

        def _ignore(self, _raw: bytes) -> None:
            pass

    return CountingSink()


def _spin_until(executor: Any, done: Any, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while not done():
        if time.monotonic() > deadline:
            raise RuntimeError("benchmark stalled: messages stopped arriving")
        executor.spin_once(timeout_sec=0.01)


def main() -> None:
    """``python -m diesel_ros.benchmarks.recorder``: print the figures as JSON."""
    json.dump({**bench_lockstep_recording(), **bench_recorder()}, sys.stdout, indent=2)
    print()


if __name__ == "__main__":
    main()
