"""The player node: timed with a rate factor, as fast as possible, and in lockstep."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64

from diesel_ros import topics
from diesel_ros.bag import write_signals
from diesel_ros.nodes.parameters import ParameterError, overrides
from diesel_ros.nodes.player import Player
from diesel_ros.nodes.qos import SAMPLE_QOS

REPO = Path(__file__).resolve().parents[2]
N = 60
TS = 0.02
SIGNALS = {
    "speed": 1500.0 + np.arange(N),
    "pump_position": np.linspace(0.2, 0.8, N),
    "opacity": 10.0 + np.arange(N) / 10,
}


@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_signals(tmp_path_factory.mktemp("play") / "bag", SIGNALS, sample_time=TS)


class Listener:
    """Collects what arrives on a few topics, in arrival order per topic."""

    def __init__(self, ctx: object, names: list[str], with_clock: bool = True) -> None:
        self.node = Node("listener", context=ctx)
        self.got: dict[str, list[float]] = {name: [] for name in names}
        for name in names:
            self.node.create_subscription(
                Float64, name, lambda m, name=name: self.got[name].append(m.data), SAMPLE_QOS
            )
        self.clock: list[int] = []
        if with_clock:
            self.node.create_subscription(
                Clock, topics.CLOCK,
                lambda m: self.clock.append(m.clock.sec * 10**9 + m.clock.nanosec), SAMPLE_QOS,
            )

    def count(self) -> int:
        return sum(len(v) for v in self.got.values())


def _player(ctx: object, bag: Path, **params: object) -> Player:
    return Player(context=ctx, parameter_overrides=overrides(
        bag=str(bag), exit_on_end=False, **params))


@pytest.mark.parametrize("params", [{"mode": "fast"}, {"mode": "timed", "rate": 8.0}],
                         ids=["fast", "timed-x8"])
def test_every_message_arrives_in_order(executor, spin, ros_context, bag, params) -> None:
    listener = Listener(ros_context, [topics.SPEED, topics.PUMP_POSITION, topics.OPACITY])
    player = _player(ros_context, bag, **params)
    executor.add_node(listener.node)
    executor.add_node(player)
    assert spin(executor, lambda: player.done and listener.count() == 3 * N, timeout=20.0)
    assert spin(executor, lambda: len(listener.clock) == N, timeout=5.0)
    assert listener.got[topics.SPEED] == list(SIGNALS["speed"])
    assert listener.got[topics.PUMP_POSITION] == list(SIGNALS["pump_position"])
    assert listener.got[topics.OPACITY] == list(SIGNALS["opacity"])
    assert listener.clock == [round(k * TS * 1e9) for k in range(N)]
    assert player.published == 3 * N


def test_topic_filter_remap_and_no_clock(executor, spin, ros_context, bag) -> None:
    listener = Listener(ros_context, ["/replay/speed", topics.PUMP_POSITION])
    player = _player(ros_context, bag, mode="fast", topics=[topics.SPEED],
                     remap=["/engine/speed:=/replay/speed"], publish_clock=False,
                     wait_for_subscribers=0.5)
    executor.add_node(listener.node)
    executor.add_node(player)
    assert spin(executor, lambda: len(listener.got["/replay/speed"]) == N, timeout=20.0)
    spin(executor, lambda: False, timeout=0.2)
    assert listener.got["/replay/speed"] == list(SIGNALS["speed"])
    assert listener.got[topics.PUMP_POSITION] == [] and listener.clock == []


class FakeEngine:
    """Answers each pump position with the next output sample, as the engine in lockstep."""

    def __init__(self, ctx: object) -> None:
        self.node = Node("fake_engine", context=ctx)
        self.speed = self.node.create_publisher(Float64, topics.SPEED, SAMPLE_QOS)
        self.k = 0
        self.commands: list[tuple[int, float]] = []  # (sample it was applied to, value)
        self.node.create_subscription(Float64, topics.PUMP_POSITION, self.on_pump, SAMPLE_QOS)

    def on_pump(self, msg: Float64) -> None:
        self.commands.append((self.k, msg.data))
        self.k += 1
        self.speed.publish(Float64(data=float(self.k)))


def test_lockstep_paces_on_the_engine(executor, spin, ros_context, bag) -> None:
    engine = FakeEngine(ros_context)
    opacity: list[tuple[int, float]] = []
    engine.node.create_subscription(
        Float64, topics.OPACITY, lambda m: opacity.append((engine.k, m.data)), SAMPLE_QOS)
    player = _player(ros_context, bag, mode="lockstep")
    executor.add_node(engine.node)
    executor.add_node(player)
    assert spin(executor, lambda: player.done, timeout=20.0)
    spin(executor, lambda: len(opacity) == N, timeout=5.0)
    # Sample k of the bag reached the engine while it was at sample k: never ahead.
    assert engine.commands == list(enumerate(SIGNALS["pump_position"]))
    assert [v for _, v in opacity] == list(SIGNALS["opacity"])
    assert player.published == 2 * N  # pump and opacity; the pace topic is never replayed


def test_bad_parameters_say_which(ros_context, bag, tmp_path) -> None:
    with pytest.raises(ParameterError, match=r"'bag'.*does not exist"):
        _player(ros_context, tmp_path / "missing")
    with pytest.raises(ParameterError, match="'bag' is required"):
        _player(ros_context, "")
    with pytest.raises(ParameterError, match="'topics'"):
        _player(ros_context, bag, topics=["/engine/nothing"])
    with pytest.raises(ParameterError, match="'remap'"):
        _player(ros_context, bag, remap=["/engine/speed"])


def test_process_exits_when_the_bag_is_done(ros_env, bag) -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "diesel_ros.nodes.player", "--ros-args", "-p", f"bag:={bag}",
         "-p", "mode:=fast", "-p", "wait_for_subscribers:=0.0"],
        cwd=REPO, env=dict(ros_env, PYTHONPATH=str(REPO)), capture_output=True, text=True,
        timeout=30,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert f"replay done: {3 * N} messages" in proc.stdout + proc.stderr
