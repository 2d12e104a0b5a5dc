"""The recorder as its own process: a clean stop loses nothing, SIGKILL loses one chunk."""

from __future__ import annotations

import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64, Int64

from diesel_ros import topics
from diesel_ros.bag import TruncatedBagError, read_signals, recover
from diesel_ros.nodes.qos import SAMPLE_QOS

REPO = Path(__file__).resolve().parents[2]
TS_NS = 100_000_000
ORDER = (*topics.ENGINE_OUTPUTS, topics.PUMP_POSITION)
N = 200
CHUNK_INTERVAL_S = 2.0


def _start_recorder(ros_env: dict[str, str], out: Path) -> subprocess.Popen[str]:
    env = dict(ros_env, PYTHONPATH=str(REPO))  # this tree, not an installed copy
    return subprocess.Popen(
        [sys.executable, "-m", "diesel_ros.nodes.recorder", "--ros-args",
         "-p", f"output:={out}", "-p", f"chunk_interval:={CHUNK_INTERVAL_S}",
         "-p", "stats_period:=0.05"],
        cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )


def _feed(executor, spin, ctx, proc: subprocess.Popen[str]) -> None:
    """Publish N samples in the engine's order; return once the recorder counted them all."""
    node = Node("fake_engine", context=ctx)
    clock = node.create_publisher(Clock, topics.CLOCK, SAMPLE_QOS)
    pubs = [node.create_publisher(Float64, t, SAMPLE_QOS) for t in ORDER]
    received: list[int] = []
    node.create_subscription(Int64, "/recorder/received", lambda m: received.append(m.data), 10)
    executor.add_node(node)
    assert spin(executor, lambda: all(p.get_subscription_count() for p in (clock, *pubs))
                or proc.poll() is not None, timeout=30.0) and proc.poll() is None
    for k in range(N):
        stamp = Clock()
        stamp.clock.sec, stamp.clock.nanosec = divmod(k * TS_NS, 1_000_000_000)
        clock.publish(stamp)
        for i, pub in enumerate(pubs):
            pub.publish(Float64(data=i * 1000.0 + k))
        if k % 50 == 49:  # a reliable KEEP_LAST(100) writer drops what was not delivered
            sent = (k + 1) * len(ORDER)
            assert spin(executor, lambda sent=sent: bool(received) and received[-1] >= sent,
                        timeout=30.0), f"recorder counted {received[-1:]} of {sent}"


@pytest.mark.parametrize("stops", [(signal.SIGINT,), (signal.SIGTERM,),
                                   (signal.SIGINT, signal.SIGINT), (signal.SIGTERM, signal.SIGINT)],
                         ids=["sigint", "sigterm", "sigint-twice", "sigterm-then-sigint"])
def test_clean_stop_loses_nothing(executor, spin, ros_context, ros_env, tmp_path,
                                  stops) -> None:
    """One signal or two in a row (Ctrl-C under ros2 launch): exit 0, bag closed, complete."""
    import time

    proc = _start_recorder(ros_env, tmp_path / "bag")
    try:
        _feed(executor, spin, ros_context, proc)
    finally:
        for stop in stops:
            proc.send_signal(stop)
            time.sleep(0.05)
        out, _ = proc.communicate(timeout=20)
    assert "closed" in out and "lost (" not in out, out
    assert proc.returncode == 0, out
    assert "Traceback" not in out and "Failed to publish" not in out, out
    assert (tmp_path / "bag" / "metadata.yaml").is_file()
    got = read_signals(tmp_path / "bag")
    assert (got.start_index, got.n_samples, got.sample_time) == (0, N, 0.1)
    np.testing.assert_array_equal(got["speed"], np.arange(N, dtype=float))
    np.testing.assert_array_equal(got["pump_position"], 5000.0 + np.arange(N))


def test_sigkill_loses_at_most_the_open_chunk(executor, spin, ros_context, ros_env,
                                              tmp_path) -> None:
    proc = _start_recorder(ros_env, tmp_path / "bag")
    try:
        _feed(executor, spin, ros_context, proc)
    finally:
        proc.kill()
        proc.communicate(timeout=20)
    with pytest.raises(TruncatedBagError, match="bag recover"):
        read_signals(tmp_path / "bag")
    report = recover(tmp_path / "bag")
    assert not report.intact
    got = read_signals(tmp_path / "bag")
    last_kept = got.start_index + got.n_samples - 1
    # Everything older than one chunk interval before the last sample is back.
    assert got.start_index == 0
    assert last_kept >= (N - 1) - round(CHUNK_INTERVAL_S / 0.1)
    np.testing.assert_array_equal(got["speed"], np.arange(got.n_samples, dtype=float))
    np.testing.assert_array_equal(got["opacity"], 4000.0 + np.arange(got.n_samples))
