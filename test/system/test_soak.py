"""The soak's own pieces, without a soak: options, /proc RSS, the summary of a run.

The soak itself runs for minutes (``make soak``, ``make bench``); here a synthetic run (a
bag written on the sample grid and the series the monitor would have kept) checks that
the summary counts what it says and fails a run that lost a sample or grew.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from diesel_ros import topics
from diesel_ros.bag.signals import write_signals
from diesel_ros.system.soak import HOG, SoakConfig, SoakError, rss_mb, summarise

N = 900  # 90 s at Ts = 0.1 s: past the reading at 1 min


def test_bad_options_are_refused_before_anything_starts(tmp_path: Path) -> None:
    with pytest.raises(SoakError, match="--duration"):
        SoakConfig(out=tmp_path / "a", duration=1.0).check()
    with pytest.raises(SoakError, match="--hogs"):
        SoakConfig(out=tmp_path / "a", hogs=-1).check()
    with pytest.raises(SoakError, match="before the end"):
        SoakConfig(out=tmp_path / "a", duration=30.0).check()
    (tmp_path / "b").mkdir()
    with pytest.raises(SoakError, match="exists"):
        SoakConfig(out=tmp_path / "b").check()
    SoakConfig(out=tmp_path / "b", force=True).check()


def test_rss_is_read_from_proc_and_none_once_the_process_is_gone() -> None:
    mine = rss_mb(os.getpid())
    assert mine is not None and 5.0 < mine < 10_000.0
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    assert rss_mb(proc.pid) is None


def test_the_hog_ends_by_itself() -> None:
    done = subprocess.run([sys.executable, "-c", HOG, "0.2"], timeout=30)
    assert done.returncode == 0


def _run_dir(tmp_path: Path, *, drop_speed_at: int | None = None, grow: float = 0.0,
             command_filed_late_at: int | None = None) -> Path:
    """A soak directory as run_soak leaves it before summarising."""
    out = tmp_path / "soak"
    out.mkdir(parents=True)
    k = np.arange(N, dtype=float)
    signals = {name: k.copy() for name in (
        "speed", "intake_pressure", "airflow", "fuel_flow", "opacity", "pump_position",
        "applied_pump_position", "reference_speed", "reference_opacity")}
    write_signals(out / "bag", signals, sample_time=0.1)
    if drop_speed_at is not None or command_filed_late_at is not None:
        _rewrite(out / "bag", drop_speed_at, command_filed_late_at)
    rss = {name: [(t, 150.0, 100.0 * (1.0 + grow * t / (N * 0.1)))
                  for t in range(0, N // 10, 10)] for name in ("engine", "controller")}
    series = {
        "report": {"samples_expected": N, "sample_time_s": 0.1, "hogs": 2,
                   "exit_codes": {"engine": 0, "controller": 0}},
        "arrivals": [[i, 10.0 + 0.1 * i + (0.3 if i == 500 else 0.0)] for i in range(N)],
        "diagnostics": {t: [[0, 0], [N - 1, 3]] for t in topics.ENGINE_DIAGNOSTICS},
        "rss": rss,
    }
    (out / "series.json").write_text(json.dumps(series))
    return out


def _rewrite(bag: Path, drop_speed_at: int | None, late_at: int | None) -> None:
    """Rewrite the bag: drop one speed message, or file one command a sample late."""
    from diesel_ros.bag.reader import iter_raw
    from diesel_ros.bag.writer import BagWriter

    messages = list(iter_raw(bag))
    for p in bag.iterdir():
        p.unlink()
    bag.rmdir()
    with BagWriter(bag, sample_time_ns=100_000_000) as writer:
        ids: dict[str, int] = {}
        for m in messages:
            k = round(m.log_time_ns / 1e8)
            if m.topic == topics.SPEED and k == drop_speed_at:
                continue
            log = m.log_time_ns + (100_000_000 if m.topic == topics.PUMP_POSITION
                                   and k == late_at else 0)
            if m.topic not in ids:
                ids[m.topic] = writer.add_connection(m.topic, m.msgtype)
            writer.write(ids[m.topic], log, m.data)


def test_a_whole_run_passes_and_its_figures_are_counted(tmp_path: Path) -> None:
    out = _run_dir(tmp_path, command_filed_late_at=300)
    report = summarise(SoakConfig(out=out))
    assert report["passed"], report["failures"]
    assert set(report["samples_recorded"].values()) == {N}
    assert report["bag_samples_without_command"] == 1  # sample 300 lost its command ...
    assert report["bag_samples_with_two_commands"] == 1  # ... to sample 301
    assert report["command_messages_short_of_samples"] == 0
    assert report["max_gap_between_samples_s"] == pytest.approx(0.4)
    assert report["late_commands"] == 3 and report["stale_episodes"] == 3
    assert report["rss"]["engine"]["growth"] == pytest.approx(0.0)
    assert (out / "soak.png").stat().st_size > 10_000
    assert json.loads((out / "soak.json").read_text())["passed"]


def test_a_lost_engine_sample_or_memory_growth_fails_the_run(tmp_path: Path) -> None:
    lost = summarise(SoakConfig(out=_run_dir(tmp_path / "a", drop_speed_at=400)))
    assert not lost["passed"]
    assert lost["failures"] == [f"{topics.SPEED}: 1 of {N} samples missing"]
    grown = summarise(SoakConfig(out=_run_dir(tmp_path / "b", grow=2.0)))
    assert not grown["passed"]
    assert all("RSS grew" in f for f in grown["failures"]) and len(grown["failures"]) == 2


def test_summarising_a_directory_without_a_soak_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(SoakError, match=r"series\.json"):
        summarise(SoakConfig(out=tmp_path))
