"""``python -m diesel_ros.benchmarks --out docs/BENCHMARKS.md`` (``make bench``).

Runs every benchmark once, prints each figure next to the reference measured beside it
in the same run, and writes the table to the given Markdown file.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any


def _physics_speed(seconds: float = 120.0) -> dict[str, float]:
    """Simulated seconds per wall second of the physics core alone (random pump steps)."""
    import numpy as np

    from diesel_ros.engine import VirtualEngine, integrator

    engine = VirtualEngine()
    engine.reset()
    pump = np.random.default_rng(0).uniform(0.1, 0.9, int(seconds / engine.sample_time))
    t0 = time.perf_counter()
    for t in pump:
        engine.step(float(t))
    wall = time.perf_counter() - t0
    return {"simulated_s": seconds, "wall_s": wall, "x_real_time": seconds / wall,
            "compiled": integrator.COMPILED}


def _physics_compiled_vs_interpreted() -> dict[str, float]:
    """The compiled sample step next to the same code interpreted (``DIESEL_ROS_JIT=0``)."""
    compiled = _physics_speed()
    code = ("import json; from diesel_ros.benchmarks.__main__ import _physics_speed; "
            "print(json.dumps(_physics_speed(20.0)))")
    env = dict(os.environ, DIESEL_ROS_JIT="0")
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                          text=True, check=True, timeout=600)
    interpreted = json.loads(done.stdout.strip().splitlines()[-1])
    return {"compiled_x_real_time": compiled["x_real_time"],
            "interpreted_x_real_time": interpreted["x_real_time"],
            "compiled_over_interpreted": compiled["x_real_time"] / interpreted["x_real_time"],
            "compiled": compiled["compiled"] and not interpreted["compiled"]}


def _soak(seconds: float) -> dict[str, Any]:
    """A short ``make soak``: the realtime loop beside a CPU hog per core (docs/FAULTS.md)."""
    from diesel_ros.system.soak import SoakConfig, run_soak

    report = run_soak(SoakConfig(out=Path("runs/bench-soak"), duration=seconds, force=True))
    keep = ("samples_expected", "samples_recorded", "command_messages_short_of_samples",
            "late_commands", "unanswered_samples", "stale_episodes", "overruns",
            "max_gap_between_samples_s", "gap_p99_s", "rss", "load_at_start", "load_at_end",
            "failures", "passed")
    return {k: report[k] for k in keep if k in report}


def source_version(root: Path | None = None) -> str:
    """The commit of the code benchmarked: ``git describe --always --dirty`` of the tree.

    ``-dirty`` marks a run of uncommitted changes, whose figures belong to no commit
    (test/test_benchmarks_file.py refuses a committed file that says so); outside a git
    checkout (an installed package) the version is ``unknown``.
    """
    for where in ([root] if root else [Path(__file__).resolve().parents[2], Path.cwd()]):
        try:
            done = subprocess.run(["git", "-C", str(where), "describe", "--always", "--dirty",
                                   "--abbrev=40"], capture_output=True, text=True, timeout=30)
        except (OSError, subprocess.TimeoutExpired):
            continue
        if done.returncode == 0 and done.stdout.strip():
            return done.stdout.strip()
    return "unknown"


def _run(name: str, fn: Callable[[], dict[str, Any]], results: dict[str, Any]) -> None:
    print(f"== {name} (load average {os.getloadavg()[0]:.1f})", flush=True)
    t0 = time.perf_counter()
    try:
        results[name] = {**fn(), "load_average_1min_after": os.getloadavg()[0]}
    except Exception as exc:  # a broken benchmark is reported, the others still run
        results[name] = {"error": f"{type(exc).__name__}: {exc}"}
    print(json.dumps(results[name], indent=2, default=str), f"({time.perf_counter() - t0:.0f} s)",
          flush=True)


def main() -> None:
    """Run every benchmark and write the Markdown table (``make bench``).

    The domain is claimed before rclpy is imported, so the DDS benchmarks never meet
    another run's traffic; everything above the ``<!-- measured -->`` marker of the
    output file is kept, so hand-written notes survive a rerun.
    """
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", type=Path, default=Path("docs/BENCHMARKS.md"))
    parser.add_argument("--realtime-seconds", type=float, default=60.0)
    parser.add_argument("--soak-seconds", type=float, default=180.0,
                        help="engine time of the short soak (0: skip it)")
    args = parser.parse_args()
    from diesel_ros.ros_env import localhost_environment

    localhost_environment(claim=True)
    from diesel_ros.benchmarks import SECTIONS, dds, realtime
    from diesel_ros.benchmarks.compare import bench_compare
    from diesel_ros.benchmarks.control_step import bench_control_step_and_nmpc
    from diesel_ros.benchmarks.nmpc import bench_nmpc
    from diesel_ros.benchmarks.nnoe import (
        bench_fit_kinds,
        bench_high_order,
        bench_nnoe,
        bench_nnoe_plain_api,
        bench_nnoe_vs_nnsysid,
    )
    from diesel_ros.benchmarks.recorder import bench_lockstep_recording, bench_recorder
    from diesel_ros.benchmarks.startup import run as bench_startup
    from diesel_ros.system.share import default_model

    version = source_version()  # before the run: the code that ran, not what came after
    load_start = os.getloadavg()[0]
    results: dict[str, Any] = {}
    _run("physics core", _physics_compiled_vs_interpreted, results)
    _run("lockstep vs ping-pong (two processes)", dds.run, results)
    # five rounds, the best of each variant: with two, one slow unrecorded round put the
    # ack-only floor at 1.44 of the unrecorded loop in one run (0.84-0.86 with five)
    _run("lockstep recorded (lossless) vs unrecorded, one process",
         lambda: bench_lockstep_recording(rounds=5), results)
    _run("recorder vs bare mcap writer", bench_recorder, results)
    _run("NNOE fit vs scipy MINPACK", bench_nnoe, results)
    _run("NNOE plain API vs OPENBLAS_NUM_THREADS=1, NNSYSID case", bench_nnoe_plain_api,
         results)
    _run("NNOE plain API vs NNSYSID nnoe in Octave (NNSYSID_DIR), NNSYSID case",
         bench_nnoe_vs_nnsysid, results)
    _run("fit nnoe vs deep, shipped bags", bench_fit_kinds, results)
    _run("fit nnoe vs deep, Wiener-Hammerstein", bench_high_order, results)
    _run("controller step vs bare eq. (21)", bench_control_step_and_nmpc, results)
    _run("NMPC solve per sample (shipped model, H = 10)", lambda: bench_nmpc(default_model()),
         results)
    _run("realtime mode 100 Hz", lambda: realtime.run(100.0, args.realtime_seconds), results)
    _run("start-up: nodes vs a bare rclpy node; ros2 launch to the first sample",
         bench_startup, results)
    if args.soak_seconds > 0:
        _run(f"soak {args.soak_seconds:g} s beside a CPU hog per core (runs/bench-soak)",
             lambda: _soak(args.soak_seconds), results)
    _run("compare --quick wall time vs its runs' own time", lambda: bench_compare(default_model()),
         results)
    missing = [name for name in SECTIONS if name not in results]
    assert not missing, f"benchmarks/__init__.py SECTIONS names no run: {missing}"
    args.out.parent.mkdir(parents=True, exist_ok=True)
    header = (f"<!-- written by `make bench` on {time.strftime('%Y-%m-%d %H:%M')} "
              f"({platform.machine()}, {platform.python_version()}) "
              f"from commit {version} at load average {load_start:.1f} -->\n")
    body = "\n".join(f"### {name}\n\n```json\n{json.dumps(r, indent=2, default=str)}\n```\n"
                     for name, r in results.items())
    marker = "<!-- measured -->"
    old = args.out.read_text() if args.out.exists() else "# Benchmarks\n\n" + marker + "\n"
    head = old.split(marker)[0] if marker in old else old
    args.out.write_text(head + marker + "\n\n" + header + "\n" + body)
    print(f"written {args.out}")


if __name__ == "__main__":
    main()
