"""The NMPC's compare front on one solver route against another, NMPC jobs alone.

``diesel-ros compare`` runs every controller; checking that a faster NMPC route keeps the
front (issue 19: every point within 2 % of the IPOPT route's) needs only the NMPC's own
jobs: the same (plant, opacity weight, seed) jobs, profiles and measurement noise as the
compare builds, run here through the ROS-free core, one after the other in this process
(the NMPC's figures do not depend on the order or the load: its budget is in
iterations). Per route it writes every run's record, the front points (medians over
seeds and profiles) and the solve CPU time per sample; beside a reference route it adds
each point's relative change and the runs whose metrics differ.

    python -m diesel_ros.benchmarks.nmpc_fronts --out runs/nmpc_fronts          # sqp vs ipopt
    python -m diesel_ros.benchmarks.nmpc_fronts --out D --routes ipopt:300,sqp  # IPOPT, 300 its
    python -m diesel_ros.benchmarks.nmpc_fronts --out D --seeds 3 --routes sqp  # no reference

A route already written under ``--out`` (``<route>.json`` with the same seeds) is read
back instead of run again, so the slow IPOPT reference is run once.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

#: the metrics of a front point, and the ones whose change is reported
METRICS = ("speed_rmse_transient", "opacity_excess")


def nmpc_jobs(model: Path, out: Path, seeds: int) -> list[Any]:
    """The compare's NMPC jobs: both plants, every opacity weight, the seeds it runs.

    Built as ``diesel-ros compare`` builds them (its grids, profiles, seeds and noise),
    from its public pieces.
    """
    from diesel_ros.system.compare import (
        TRAINING_PROFILE,
        CompareConfig,
        profile_directory,
        seeds_for,
    )
    from diesel_ros.system.compare_jobs import Job, with_out
    from diesel_ros.system.loop import model_timing

    cfg = CompareConfig(model=model, out=out, seeds=seeds)
    pdir = profile_directory()
    delay, _ = model_timing(model)
    train = (TRAINING_PROFILE, str(pdir / f"{TRAINING_PROFILE}.yaml"))
    evaluate = tuple((name, str(pdir / f"{name}.yaml")) for name in cfg.profiles)
    return [with_out(Job(plant=plant, controller="nmpc", value=float(w), seed=seed,
                         model=str(model), out="", evaluate=evaluate, train=train,
                         delay=delay, noise=cfg.noise), out)
            for plant in cfg.plants for w in cfg.opacity_weight
            for seed in seeds_for(cfg, plant, "nmpc")]


_MODELS: dict[str, Any] = {}


def _controller(job: Any, path: str, solver: str, max_iter: int | None = None) -> Any:
    """The controller the compare's core route builds for ``job``, on ``solver``.

    ``max_iter`` None keeps the configuration's iteration budget per start.
    """
    from diesel_ros.control.nmpc import NmpcConfig, NmpcController
    from diesel_ros.identification import load_model
    from diesel_ros.system.loop import load_profile, pump_for_speed

    if job.model not in _MODELS:
        _MODELS[job.model] = load_model(Path(job.model))
    profile = load_profile(path)
    t0 = pump_for_speed(profile.speed(0), profile.sample_time)
    config = NmpcConfig(opacity_weight=float(job.value), init_command=t0, solver=solver)
    if max_iter is not None:
        config = replace(config, max_iter=int(max_iter))
    return NmpcController(_MODELS[job.model], config)


def run_route(model: Path, out: Path, seeds: int, route: str) -> dict[str, Any]:
    """Every NMPC job on ``route``: records, fronts, solve times.

    ``route`` is a solver ("sqp" or "ipopt"), optionally with its iteration budget per
    start: "ipopt:300".
    """
    solver, _, budget = route.partition(":")
    max_iter = int(budget) if budget else None
    from diesel_ros.system.compare_jobs import evaluate_core
    from diesel_ros.system.compare_report import fronts, nmpc_stats

    started = time.perf_counter()
    runs: list[dict[str, Any]] = []
    for job in nmpc_jobs(model, out / route.replace(":", "_"), seeds):
        for name, path in job.evaluate:
            ctrl = _controller(job, path, solver, max_iter)
            runs.append(evaluate_core(job, name, path, ctrl))
    solve_ms = [x for r in runs for x in r.pop("solve_ms")]
    cpu_ms = [x for r in runs for x in r.pop("solve_cpu_ms")]
    points = {}
    for plant, front in fronts(runs).items():
        for p in front["controllers"]["nmpc"]["points"]:
            points[f"{plant} w{p['value']:g}"] = {m: p[m]["median"] for m in METRICS}
    return {"solver": route, "seeds": seeds, "runs": runs, "points": points,
            "solve": nmpc_stats(solve_ms, cpu_ms), "wall_s": time.perf_counter() - started}


def against(result: dict[str, Any], ref: dict[str, Any], rel: float = 1e-3) -> dict[str, Any]:
    """Each front point's relative change against ``ref``, and the runs that differ.

    A run differs where a metric moves by more than ``rel`` (relative): the two solvers'
    tolerances alone move the metrics by less, a different plan in one sample by more.
    """
    change = {name: {m: (p[m] - ref["points"][name][m]) / max(abs(ref["points"][name][m]),
                                                                  1e-3)
                     for m in METRICS}
              for name, p in result["points"].items()}

    def key(r: dict[str, Any]) -> tuple[Any, ...]:
        return (r["plant"], r["value"], r["seed"], r["profile"])

    theirs = {key(r): r for r in ref["runs"]}
    differ = [list(key(r)) + [round(r[m] - theirs[key(r)][m], 4) for m in METRICS]
              for r in result["runs"]
              if any(abs(r[m] - theirs[key(r)][m]) > rel * max(abs(theirs[key(r)][m]), 1e-2)
                     for m in METRICS)]
    worst = max(abs(v) for c in change.values() for v in c.values())
    return {"reference": ref["solver"], "change": change, "max_abs_change": worst,
            "runs_differing": len(differ), "runs": len(result["runs"]),
            "differing": differ}


def main() -> None:
    """Run the routes (the first is the reference) and print the comparison."""
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--model", type=Path, default=None,
                        help="identified model (default: the shipped one)")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--routes", default="ipopt,sqp",
                        help="solvers, comma-separated, each optionally with its "
                             "iteration budget (ipopt:300); the first is the reference")
    parser.add_argument("--rerun", action="store_true",
                        help="run every route again, even one already written")
    args = parser.parse_args()
    routes = args.routes.split(",")
    for route in routes:
        solver, _, budget = route.partition(":")
        if solver not in ("sqp", "ipopt") or (budget and not budget.isdigit()):
            parser.error(f"a route is sqp or ipopt, optionally :ITERATIONS, got {route!r}")
    if args.seeds < 1:
        parser.error(f"--seeds must be at least 1, got {args.seeds}")
    from diesel_ros.system.share import default_model

    model = args.model or default_model()
    args.out.mkdir(parents=True, exist_ok=True)
    results = []
    for i, solver in enumerate(routes):
        path = args.out / f"{solver.replace(':', '_')}.json"
        old = json.loads(path.read_text()) if path.is_file() else None
        # the reference is reused when it matches; the routes under test always run
        if old and old.get("seeds") == args.seeds and i == 0 and not args.rerun:
            results.append(old)
            continue
        res = run_route(model, args.out, args.seeds, solver)
        path.write_text(json.dumps(res, indent=1))
        results.append(res)
    summary: dict[str, Any] = {}
    for res in results:
        summary[res["solver"]] = {"points": res["points"], "solve": res["solve"],
                                  "wall_s": res["wall_s"]}
        if res is not results[0]:
            cmp = against(res, results[0])
            summary[res["solver"]]["vs_reference"] = {k: v for k, v in cmp.items()
                                                      if k != "differing"}
            name = f"{res['solver']}_vs_{results[0]['solver']}".replace(":", "_")
            (args.out / f"{name}.json").write_text(
                json.dumps(cmp, indent=1))
    print(json.dumps(summary, indent=2, default=float))


if __name__ == "__main__":
    main()
