"""Per-sample solve time of the NMPC per solver route, closed loop on the identified model.

Real time at Ts = 0.1 s needs every sample's solves (both starts) well inside 100 ms; the
goal is a median of 1 ms and a p99 of 5 ms of CPU time. The figure that matters is the
tail: a median hides the few hard samples at the reference steps, where the feedforward
start runs too and the solver needs the most iterations. The loop runs the paper's
Fig. 11 accelerations on the neural plant (the identified model as the engine, so
prediction and plant agree and the solver, not model error, is timed) at the opacity
weights of ``diesel-ros compare``, once per route, all in the same run:

- ``ipopt-sx``: the first version's route (IPOPT, exact Hessian, CasADi's SX virtual
  machine), the reference;
- ``ipopt-codegen``: the same with the problem's functions compiled;
- ``sqp-<qp>-sx`` / ``sqp-<qp>-codegen``: CasADi's SQP method, exact Hessian clipped
  convex, with each dense QP solver the wheel carries.

Times are CPU time of the solving thread (``time.thread_time``): on a shared machine the
wall time also counts the neighbours. Each route reports the closed-loop metrics of every
weight beside its times, so a faster route that changes the control shows it.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from diesel_ros.control.metrics import closed_loop_metrics
from diesel_ros.control.nmpc import NmpcConfig, NmpcController
from diesel_ros.control.runner import run_closed_loop

#: (solver, qp_solver, codegen) of every route, the reference first
ROUTES: tuple[tuple[str, str, bool], ...] = (
    ("ipopt", "daqp", False), ("ipopt", "daqp", True),
    ("sqp", "daqp", False), ("sqp", "daqp", True), ("sqp", "qrqp", True),
    ("sqp", "qpoases", True), ("sqp", "osqp", True))


def _percentiles(ms: list[float]) -> dict[str, float]:
    a = np.asarray(ms, dtype=float)
    return {"median": float(np.median(a)), "p99": float(np.percentile(a, 99)),
            "max": float(a.max())}


def bench_route(model: Any, profile: Any, weights: Sequence[float], solver: str,
                qp_solver: str, codegen: bool, horizon: int = 10) -> dict[str, Any]:
    """One route: pooled CPU and wall ms per sample, and each weight's closed loop."""
    from diesel_ros.identification.plant import NeuralEnginePlant

    cpu: list[float] = []
    wall: list[float] = []
    per: dict[str, Any] = {}
    built = time.perf_counter()
    route = ""
    for w in weights:
        cfg = NmpcConfig(horizon=horizon, opacity_weight=w, solver=solver,
                         qp_solver=qp_solver, codegen=codegen)
        probe = NmpcController(model, cfg)
        if not route:  # the first build: includes a compile when nothing is cached
            built, route = time.perf_counter() - built, probe.route
        t0 = probe.steady_pump(profile.speed(0))
        ctrl = NmpcController(model, NmpcConfig(**{**cfg.__dict__, "init_command": t0}))
        run = run_closed_loop(NeuralEnginePlant(model, model.sample_time, t0), ctrl, profile)
        m = closed_loop_metrics(run, model.sample_time)
        cpu += list(ctrl.solve_cpu_ms)
        wall += list(ctrl.solve_ms)
        stats = ctrl.solve_stats()
        per[f"w{w:g}"] = {
            "speed_rmse_transient": float(m["speed_rmse_transient"]),
            "opacity_excess": float(m["opacity_excess"]),
            "cpu_ms_median": stats["solve_cpu_ms_median"],
            "cpu_ms_p99": stats["solve_cpu_ms_p99"],
            **{k: int(stats[k]) for k in ("failures", "slow", "inexact")}}
    return {"route": route, "build_s": float(built), "cpu_ms": _percentiles(cpu),
            "wall_ms": _percentiles(wall), "weights": per}


def bench_nmpc(model_dir: Path | str, weights: Sequence[float] = (0.0, 0.3, 3.0, 30.0),
               horizon: int = 10,
               routes: Sequence[tuple[str, str, bool]] = ROUTES) -> dict[str, Any]:
    """Every route side by side, each with its largest closed-loop metric change.

    The change is relative, against the first route (the reference, ``ipopt-sx``), over
    every weight's transient speed RMSE and opacity excess.

    Args:
        model_dir: an identified model directory (``diesel-ros identify --out``).
        weights: the opacity weights w_Op to run.
        horizon: H, samples.
        routes: (solver, qp_solver, codegen) of each route; the first is the reference.
    """
    from diesel_ros.identification import load_model
    from diesel_ros.signals.reference import acceleration_profile

    model = load_model(Path(model_dir))
    profile = acceleration_profile(model.sample_time)
    out: dict[str, Any] = {"horizon": horizon, "delay": model.delay,
                           "samples_per_run": profile.n_samples, "weights": list(weights),
                           "time": "CPU of the solving thread, ms per sample (both starts)"}
    results = [bench_route(model, profile, weights, *r, horizon=horizon) for r in routes]
    ref = results[0]["weights"]
    for res in results:
        change = 0.0
        for key, point in res["weights"].items():
            for metric in ("speed_rmse_transient", "opacity_excess"):
                a, b = point[metric], ref[key][metric]
                change = max(change, abs(a - b) / max(abs(b), 1e-3))
        res["max_metric_change_vs_reference"] = change
        name = res["route"]
        out[name if name not in out else f"{name} (codegen unavailable)"] = res
    return out
