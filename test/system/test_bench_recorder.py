"""The recorder benchmark runs, loses nothing and reports both executors."""

from __future__ import annotations

from diesel_ros.benchmarks.recorder import bench_lockstep_recording, bench_recorder


def test_bench_recorder_reports_rates_and_ratios() -> None:
    result = bench_recorder(n_samples=300, burst=50)
    for name in ("single", "events"):
        assert result[f"{name}_recorder_msgs_per_s"] > 0
        assert result[f"{name}_raw_subscription_msgs_per_s"] > 0
        assert 0 < result[f"{name}_ratio"] == (
            result[f"{name}_recorder_msgs_per_s"] / result["bare_mcap_msgs_per_s"]
        )
    for name in ("single", "events"):  # publication stamps, exact under bursts, on both
        assert result[f"{name}_stamps_exact"] == 1.0
    assert result["messages"] == 300 * 6


def test_bench_lockstep_recording_puts_both_loops_side_by_side() -> None:
    result = bench_lockstep_recording(n_samples=120, rounds=1, executors=("events",))
    assert result["samples"] == 120
    recorded, unrecorded = (result["events_recorded_samples_per_s"],
                            result["events_unrecorded_samples_per_s"])
    assert recorded > 0 and unrecorded > 0
    assert result["events_recorded_over_unrecorded"] == recorded / unrecorded
    for variant in ("dds", "per_message", "ack_only"):  # the DDS route and its floor beside
        assert result[f"events_{variant}_over_unrecorded"] == (
            result[f"events_{variant}_samples_per_s"] / unrecorded)
        assert result[f"events_{variant}_cpu_us"] > 0
        assert result[f"events_{variant}_over_unrecorded_cpu"] == (
            result["events_unrecorded_cpu_us"] / result[f"events_{variant}_cpu_us"])
