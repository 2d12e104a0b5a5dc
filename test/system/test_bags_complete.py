"""Every run with a bag holds every sample on the k*Ts grid, none lost.

In lockstep the engine waits for the recorder's acknowledgment of each whole sample
(outputs, command, references), so even a recorder in its own process, slower than the
loop, cannot fall behind far enough for a DDS history to overflow; ``diesel-ros record``
taps its publishers instead (nodes/recorder_tap.py) and needs no acknowledgment.
"""

from __future__ import annotations

from pathlib import Path

from diesel_ros.bag import bag_info, read_signals
from diesel_ros.bag.metadata import LOST_KEY
from diesel_ros.system.loop import LoopSpec, at_rest, load_profile, run_loop
from diesel_ros.system.processes import run_processes
from diesel_ros.system.record import record

SIGNALS = ("speed", "intake_pressure", "airflow", "fuel_flow", "opacity", "pump_position",
           "reference_speed", "reference_opacity")


def _complete(bag: Path, n: int, signals: tuple[str, ...] = SIGNALS) -> None:
    got = read_signals(bag)  # raises on a missing or doubled sample
    assert (got.start_index, got.n_samples, got.sample_time) == (0, n, 0.1)
    assert all(s in got.signals and len(got.signals[s]) == n for s in signals)
    assert bag_info(bag).custom_data.get(LOST_KEY) == "0"


def _spec(bag: Path, n: int) -> LoopSpec:
    profile = load_profile("")
    return LoopSpec(n_samples=n, controller="baseline", bag=bag,
                    **at_rest(profile, "baseline"))


def test_record_bag_is_complete(tmp_path: Path) -> None:
    record(tmp_path / "bag", 300, seed=3, noise=True)
    _complete(tmp_path / "bag", 300, SIGNALS[:6])


def test_record_on_the_events_executor_is_complete_and_equal(tmp_path: Path) -> None:
    # arrival stamps and their ack: the same bag as the source-time stamps give
    record(tmp_path / "single", 200, seed=3)
    record(tmp_path / "events", 200, seed=3, executor="events")
    _complete(tmp_path / "events", 200, SIGNALS[:6])
    single, events = read_signals(tmp_path / "single"), read_signals(tmp_path / "events")
    for name in SIGNALS[:6]:
        assert list(events.signals[name]) == list(single.signals[name]), name


def test_tapped_record_holds_what_the_dds_route_holds(tmp_path: Path) -> None:
    # record's default: the recorder takes the messages from the publishers' publish calls,
    # no ack; the same messages on the same stamps as through DDS with the ack, both executors
    from diesel_ros.bag import iter_raw

    for executor in ("events", "single"):
        record(tmp_path / f"tap_{executor}", 150, seed=3, executor=executor)
        record(tmp_path / f"dds_{executor}", 150, seed=3, executor=executor, tap=False)
        _complete(tmp_path / f"tap_{executor}", 150, SIGNALS[:6])
        tapped, dds = ([(m.topic, m.log_time_ns, bytes(m.data))
                        for m in iter_raw(tmp_path / f"{way}_{executor}")]
                       for way in ("tap", "dds"))
        assert sorted(tapped) == sorted(dds), executor
        assert bag_info(tmp_path / f"tap_{executor}").topics == bag_info(
            tmp_path / f"dds_{executor}").topics


def test_one_process_events_loop_bag_is_complete(tmp_path: Path) -> None:
    spec = _spec(tmp_path / "bag", 150)
    spec.executor = "events"
    run_loop(spec)
    _complete(tmp_path / "bag", 150)


def test_one_process_loop_bag_is_complete(tmp_path: Path) -> None:
    run_loop(_spec(tmp_path / "bag", 120))
    _complete(tmp_path / "bag", 120)


def test_one_process_per_node_loop_bag_is_complete(tmp_path: Path) -> None:
    run_processes(_spec(tmp_path / "bag", 120))
    _complete(tmp_path / "bag", 120)
