"""Per-sample solve time of the NMPC, closed loop on the identified model.

Real time at Ts = 0.1 s needs every sample's solves (both starts) well inside 100 ms.
The figure that matters is the tail: a median hides the few hard samples at the
reference steps, where the feedforward start runs too and IPOPT needs the most
iterations. The loop runs the paper's Fig. 11 accelerations on the neural plant (the
identified model as the engine, so prediction and plant agree and the solver, not model
error, is timed), at several opacity weights, and pools the samples.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from diesel_ros.control.nmpc import NmpcConfig, NmpcController
from diesel_ros.control.runner import run_closed_loop


def bench_nmpc(model_dir: Path | str, weights: Sequence[float] = (0.0, 1.0, 10.0),
               horizon: int = 10) -> dict[str, Any]:
    """Median and p99 of the per-sample solve time (ms), pooled and per opacity weight.

    Args:
        model_dir: an identified model directory (``diesel-ros identify --out``).
        weights: the opacity weights w_Op to run.
        horizon: H, samples.
    """
    from diesel_ros.identification import load_model
    from diesel_ros.identification.plant import NeuralEnginePlant
    from diesel_ros.signals.reference import acceleration_profile

    model = load_model(Path(model_dir))
    profile = acceleration_profile(model.sample_time)
    pooled: list[float] = []
    out: dict[str, Any] = {"horizon": horizon, "delay": model.delay,
                           "samples_per_run": profile.n_samples}
    for w in weights:
        probe = NmpcController(model, NmpcConfig(horizon=horizon, opacity_weight=w))
        t0 = probe.steady_pump(profile.speed(0))
        ctrl = NmpcController(model, NmpcConfig(horizon=horizon, opacity_weight=w,
                                                init_command=t0))
        run_closed_loop(NeuralEnginePlant(model, model.sample_time, t0), ctrl, profile)
        stats = ctrl.solve_stats()
        pooled += list(ctrl.solve_ms)
        out[f"w{w:g}"] = {k: stats[k] for k in ("solve_ms_median", "solve_ms_p99",
                                                 "failures", "slow", "inexact")}
    ms = np.asarray(pooled)
    out["solve_ms_median"] = float(np.median(ms))
    out["solve_ms_p99"] = float(np.percentile(ms, 99))
    out["solve_ms_max"] = float(ms.max())
    return out
