"""Wall time of ``diesel-ros compare --quick`` against the work inside it, in one run.

The figure users wait for is the command's wall time. Beside it: the summed wall time of
its evaluated runs' loops (each timed where it ran) and the engine time they simulate.
``runs_share_of_wall`` = summed loop time / wall time says how much of the wait is the
closed loops themselves (the rest: NN_U's training passes, spawning the workers, the
figures); ``x_real_time`` = engine seconds / wall seconds what the whole command
delivers. A full compare (more seeds and profiles) does the same kind of work many times
over; docs/COMPARE.md quotes its wall time from its own run.
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path
from typing import Any


def bench_compare(model: Path, workers: int = 2,
                  plants: tuple[str, ...] = ("neural", "physics")) -> dict[str, Any]:
    """Run the quick compare once on ``model``; wall time next to the runs' own time."""
    from diesel_ros.system.compare import CompareConfig, run_compare
    from diesel_ros.system.loop import model_timing

    lines: list[str] = []
    with tempfile.TemporaryDirectory(prefix="diesel_bench_compare_") as tmp:
        cfg = CompareConfig.quick(Path(model), Path(tmp) / "compare", plants=plants,
                                  workers=workers, report=lines.append)
        t0 = time.perf_counter()
        result = run_compare(cfg)
        wall = time.perf_counter() - t0
    runs = result["runs"]
    run_s = sum(float(r["wall_s"]) for r in runs)
    engine_s = model_timing(model)[1] * sum(int(r["samples"]) for r in runs)
    out: dict[str, Any] = {
        "what": f"compare --quick, plants {list(plants)}, {workers} workers",
        "wall_s": wall,
        "runs": len(runs),
        "summed_run_wall_s": run_s,
        # the evaluated runs' own loops; the rest is NN_U's training passes, worker start-up
        "runs_share_of_wall": run_s / wall,
        "nmpc_solve_cpu_ms_p99": result["nmpc"].get("solve_cpu_ms_p99"),
        "nmpc_solve_cpu_ms_median": result["nmpc"].get("solve_cpu_ms_median"),
        "load_average_1min": os.getloadavg()[0],
    }
    out["engine_s"] = engine_s
    out["x_real_time"] = engine_s / wall
    return out
