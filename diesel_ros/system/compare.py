"""``diesel-ros compare``: trade-off fronts of NN_U, a tuned PI + smoke map, and an NMPC.

What a skeptical reviewer asks of the paper's claim, measured: for each plant, each
controller is run over a grid of its own trade-off knob (NN_U's eta_Op, the smoke
limiter's lambda_min, the NMPC's opacity weight) and several seeds, on evaluation
profiles the neural controller never trained on; the front of a controller is, per knob
value, the median (and min-max) over seeds and profiles of the transient speed RMSE
against the opacity excess. Steps:

1. the baseline's PI gains are tuned once, by a grid search on the training profile on
   the noise-free physics plant at the shipped lambda_min = 1.2: the fastest transient
   speed RMSE whose overshoot after a rise stays within ``OVERSHOOT_RPM``;
2. every (plant, controller, knob value, seed) is one :class:`~.compare_jobs.Job`: NN_U
   is trained online on the training profile from ``starts`` network seeds (the first
   is the seed), each start runs the validation profile, and the one of lowest speed
   RMSE there is kept; then every evaluation profile is run (NN_U learning on, from the
   kept weights, or frozen) and recorded; the baseline and the
   NMPC are evaluated directly. On the physics plant the sensors carry the shipped bags'
   measurement noise, seeded by the seed, so every controller sees several noise draws;
   on the noise-free neural plant the baseline and the NMPC run once (seed 0): a second
   seed would repeat the run bit for bit. With ``pretrain`` NN_U starts from a network
   fitted by DAgger to the NMPC (:mod:`diesel_ros.control.pretraining`): one job per
   eta_Op fills the cache of those first, then the online passes refine it;
3. the jobs go to a ``concurrent.futures`` executor: worker processes here, or a Dask
   cluster's executor with ``scheduler`` (the workers must see ``out``: shared disk).
   They run through the ROS-free core (``route="core"``, the objects the nodes wrap in
   ``control.run_closed_loop``); with ``cross_check`` the first job of every (plant,
   controller) runs again through the nodes in lockstep with a bag, and its figures
   are compared with the core's (``compare.json["cross_check"]``, equal to 1e-9);
4. ``compare.json`` holds every run (each with the ``route`` it took), the fronts with
   their hypervolumes, the NMPC's solve times, the tuning search and the cross-check;
   ``fronts_<plant>.png`` draws the fronts.
"""

from __future__ import annotations

import concurrent.futures as cf
import json
import multiprocessing
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from diesel_ros.control.overrides import nn_u_overrides, nn_u_settings
from diesel_ros.progress import Progress, expect
from diesel_ros.system.compare_jobs import (
    Job,
    cross_check,
    pretraining_data,
    run_job,
    with_out,
)
from diesel_ros.system.compare_report import fronts, nmpc_stats

__all__ = ["CompareConfig", "profile_directory", "run_compare", "tune_baseline"]

#: the governor may overshoot a rising reference by this much at most, rpm.
OVERSHOOT_RPM = 20.0

EVALUATION_PROFILES = ("fig11", "tip_in_out", "ramps")
TRAINING_PROFILE = "training"
#: the profile that picks among NN_U's training starts (compare_jobs._best_start)
VALIDATION_PROFILE = "validation"
#: hidden units of the pre-trained NN_U: 10 cannot hold the NMPC's law (a fit RMS of
#: 0.033 pump units on the DAgger set against 0.017 with 20)
PRETRAIN_HIDDEN = 20


@dataclass
class CompareConfig:
    """Grids, seeds and profiles of one compare (defaults: the full comparison)."""

    model: Path
    out: Path
    plants: tuple[str, ...] = ("neural", "physics")
    seeds: int = 10
    eta_op: tuple[float, ...] = (0.0, 0.2, 0.5, 1.0, 3.0, 10.0, 30.0)
    lambda_min: tuple[float, ...] = (0.0, 1.1, 1.2, 1.3, 1.4, 1.5)  #: 0: no limiter
    opacity_weight: tuple[float, ...] = (0.0, 0.3, 3.0, 30.0)
    kp_grid: tuple[float, ...] = (1e-3, 1.5e-3, 2e-3, 3e-3)
    ti_grid: tuple[float, ...] = (0.3, 0.4, 0.6, 0.9)
    profiles: tuple[str, ...] = EVALUATION_PROFILES
    passes: tuple[int, int, float] = (2, 4, 0.02)
    workers: int = 2
    scheduler: str = ""
    noise: bool = True
    profile_dir: Path | None = None
    route: str = "core"  #: the bulk's route: "core" (ROS-free) or "nodes"
    law: str = ""  #: NN_U's learning law ("paper" or "robust"); "" = the controller's default
    #: NN_U's ``network.opacity_smoothing``; None = the controller's default
    opacity_smoothing: float | None = None
    #: NN_U's ``learning.recurrent_cap``; None = the controller's default
    recurrent_cap: float | None = None
    cross_check: bool = True  #: one job per (plant, controller) through the nodes too
    #: NN_U pre-trained by DAgger on the NMPC (extended inputs) before its online passes;
    #: False (the default, the better front in docs/COMPARE.md): the paper's NN_U, eq.
    #: (23)'s five inputs, learning online from its initial law
    pretrain: bool = False
    #: the DAgger data sets' cache; None: $XDG_CACHE_HOME (else ~/.cache)/diesel_ros/pretraining
    pretrain_cache: Path | None = None
    pretrain_size: tuple[int, int] = (8, 2)  #: DAgger's random profiles and rounds
    #: NN_U keeps learning (eq. (21)) during its evaluation runs, as the controller node
    #: does by default, each profile from the trained weights and P; False: evaluated with
    #: frozen weights (``--frozen``: what it learned on the training profile, alone)
    adapt: bool = True
    #: NN_U's training starts per job (network seeds); the one that tracks speed best on
    #: the validation profile is kept. 1: the job's seed alone, no validation run
    starts: int = 5
    report: Callable[[str], None] = field(default_factory=Progress)  #: lines or a bar

    def __post_init__(self) -> None:
        nn_u_overrides(self.law, self.opacity_smoothing, self.recurrent_cap)  # checks them

    @classmethod
    def quick(cls, model: Path, out: Path, **kw: Any) -> CompareConfig:
        """The small compare of the tests: two knob values each, one seed, one profile.

        The PI gains are not searched (the shipped ones), NN_U trains one pass from one
        start; its
        pre-training runs DAgger on the training profile alone, one round.
        """
        base: dict[str, Any] = {
            "seeds": 1, "eta_op": (0.0, 1.0), "lambda_min": (0.0, 1.3),
            "opacity_weight": (0.0, 3.0), "kp_grid": (1.5e-3,), "ti_grid": (0.4,),
            "profiles": ("fig11",), "passes": (1, 1, 0.02), "pretrain_size": (0, 1),
            "starts": 1}
        return cls(model=model, out=out, **{**base, **kw})


def profile_directory() -> Path:
    """config/profiles of the installed package, else of this source tree."""
    from diesel_ros.system.share import share_directory

    try:
        installed = share_directory() / "config" / "profiles"
        if (installed / f"{TRAINING_PROFILE}.yaml").is_file():
            return installed
    except FileNotFoundError:
        pass
    return Path(__file__).resolve().parents[2] / "config" / "profiles"


@contextmanager
def executor(workers: int, scheduler: str) -> Iterator[cf.Executor]:
    """Worker processes (spawned: a fresh interpreter each) or a Dask cluster's executor."""
    if scheduler:
        from distributed import Client

        with Client(scheduler, timeout="20s") as client:
            yield client.get_executor(pure=False)
        return
    ctx = multiprocessing.get_context("spawn")
    pool = cf.ProcessPoolExecutor(max_workers=workers, mp_context=ctx)
    try:
        yield pool
    except BaseException:
        # an interrupt or a failed job: drop the queued jobs instead of running them all
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown(wait=True)


def _line(what: str, done: int, total: int, r: dict[str, Any]) -> str:
    gains = f" kp {r['kp']:g} ti {r['ti']:g}" if what == "tuning" else ""
    return (f"[{what} {done}/{total}] {r['plant']} {r['controller']} "
            f"{r['knob']}={r['value']:g}{gains} seed {r['seed']} {r['profile']}: transient "
            f"{r['speed_rmse_transient']:.1f} rpm, excess {r['opacity_excess']:.2f} %*s, "
            f"peak {r['opacity_peak']:.1f} % ({r['wall_s']:.1f} s)")


def fan_out(pool: cf.Executor, jobs: Sequence[Job], report: Callable[[str], None],
            what: str) -> list[dict[str, Any]]:
    """Run ``jobs`` on ``pool``; one progress line per finished run, records in job order.

    On an interrupt or a failed job the jobs not started yet are cancelled.
    """
    futures = {pool.submit(run_job, job): i for i, job in enumerate(jobs)}
    total = sum(len(job.evaluate) for job in jobs)
    expect(report, total, what)  # a bar of the runs on a terminal
    done = 0
    results: list[list[dict[str, Any]]] = [[] for _ in jobs]
    try:
        for fut in cf.as_completed(futures):
            results[futures[fut]] = fut.result()
            for r in results[futures[fut]]:
                done += 1
                report(_line(what, done, total, r))
    except BaseException:
        for fut in futures:
            fut.cancel()
        raise
    return [r for rs in results for r in rs]


def tune_baseline(cfg: CompareConfig, pool: cf.Executor, base: Job) -> dict[str, Any]:
    """The grid search of the PI gains on the training profile (module docstring, step 1)."""
    jobs = [with_out(replace(base, plant="physics", controller="baseline", value=1.2,
                             seed=0, noise=False, gains=(kp, ti), evaluate=(base.train,)),
                     cfg.out / "tuning" / f"kp{kp:g}_ti{ti:g}")
            for kp in cfg.kp_grid for ti in cfg.ti_grid]
    records = fan_out(pool, jobs, cfg.report, "tuning")
    grid = [{"kp": j.gains[0], "ti": j.gains[1], "speed_rmse_transient": r["speed_rmse_transient"],
             "overshoot": r["overshoot"]} for j, r in zip(jobs, records, strict=True)]
    ok = [g for g in grid if g["overshoot"] <= OVERSHOOT_RPM] or grid
    best = min(ok, key=lambda g: g["speed_rmse_transient"])
    return {"criterion": f"min transient speed RMSE with overshoot <= {OVERSHOOT_RPM:g} rpm, "
                         "physics plant without noise, lambda_min 1.2, training profile",
            "kp": best["kp"], "ti": best["ti"], "grid": grid}


def seeds_for(cfg: CompareConfig, plant: str, controller: str) -> range:
    """The seeds a (plant, controller) runs: one where nothing is random.

    A seed draws NN_U's initial weights and the physics plant's measurement noise; the
    baseline and the NMPC on a noise-free plant would repeat the same run bit for bit.
    """
    random = controller == "neural" or (plant == "physics" and cfg.noise)
    return range(cfg.seeds if random else 1)


def _jobs(cfg: CompareConfig, base: Job, gains: tuple[float, float]) -> list[Job]:
    grids = {"neural": cfg.eta_op, "baseline": cfg.lambda_min, "nmpc": cfg.opacity_weight}
    jobs = []
    for plant in cfg.plants:
        for controller, values in grids.items():
            for value in values:
                extra = _neural_extra(cfg) if controller == "neural" else {}
                for seed in seeds_for(cfg, plant, controller):
                    job = replace(base, plant=plant, controller=controller, value=float(value),
                                  seed=seed, gains=gains, extra=extra,
                                  pretrain=cfg.pretrain and controller == "neural",
                                  adapt=cfg.adapt and controller == "neural")
                    jobs.append(with_out(job, cfg.out / "runs"))
    # the longest first (NN_U trains), so the pool is not left waiting on a straggler
    return sorted(jobs, key=lambda j: j.controller != "neural")


def _neural_extra(cfg: CompareConfig) -> dict[str, object]:
    """NN_U's parameters beyond the defaults: law, smoothing, recurrence, pre-trained inputs."""
    extra = nn_u_overrides(cfg.law, cfg.opacity_smoothing, cfg.recurrent_cap)
    if cfg.pretrain:
        extra.update({"network.inputs": "extended", "network.hidden": PRETRAIN_HIDDEN})
    return extra


def pretraining_cache(cfg: CompareConfig) -> Path:
    """Where the DAgger data sets are cached: ``--pretrain-cache``, else the user's cache.

    Not under ``out``: a compare writes ``out`` afresh, and the sets (a minute of NMPC
    solves per eta_Op) are the same for every compare of the same model and settings.
    """
    if cfg.pretrain_cache is not None:
        return cfg.pretrain_cache
    import os

    root = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(root) / "diesel_ros" / "pretraining"


def run_pretraining(cfg: CompareConfig, pool: cf.Executor, jobs: Sequence[Job]
                    ) -> list[dict[str, Any]]:
    """One job per eta_Op fills the cache of DAgger data sets before the neural jobs."""
    firsts: dict[float, Job] = {}
    for job in jobs:
        if job.controller == "neural" and job.pretrain:
            firsts.setdefault(job.value, job)
    futures = [pool.submit(pretraining_data, job) for job in firsts.values()]
    out = []
    for i, fut in enumerate(cf.as_completed(futures)):
        r = fut.result()
        cfg.report(f"[pretraining {i + 1}/{len(futures)}] eta_op={r['eta_op']:g}: "
                   f"{r['samples']} labelled samples ({r['wall_s']:.1f} s)")
        out.append(r)
    return sorted(out, key=lambda r: r["eta_op"])


def _base_job(cfg: CompareConfig) -> Job:
    from diesel_ros.system.loop import model_timing

    pdir = cfg.profile_dir or profile_directory()
    names = (*cfg.profiles, TRAINING_PROFILE, *((VALIDATION_PROFILE,) if cfg.starts > 1 else ()))
    paths = {name: str(pdir / f"{name}.yaml") for name in names}
    for name, path in paths.items():
        if not Path(path).is_file():
            raise FileNotFoundError(f"profile {name!r} not found: {path}")
    delay, _ = model_timing(cfg.model)
    return Job(plant="", controller="neural", value=0.0, seed=0, model=str(cfg.model),
               out="", evaluate=tuple((n, paths[n]) for n in cfg.profiles),
               train=(TRAINING_PROFILE, paths[TRAINING_PROFILE]), delay=delay,
               starts=cfg.starts,
               validation=((VALIDATION_PROFILE, paths[VALIDATION_PROFILE]) if cfg.starts > 1
                           else None),
               noise=cfg.noise, passes=cfg.passes, route=cfg.route,
               pretrain_cache=str(pretraining_cache(cfg)), pretrain_size=cfg.pretrain_size)


def cross_check_jobs(jobs: Sequence[Job], root: Path) -> list[Job]:
    """The first job of each (plant, controller), to run again through the nodes."""
    seen: dict[tuple[str, str], Job] = {}
    for job in jobs:
        seen.setdefault((job.plant, job.controller), job)
    return [with_out(replace(job, route="nodes"), root) for job in seen.values()]


def run_cross_check(cfg: CompareConfig, pool: cf.Executor, jobs: Sequence[Job],
                    runs: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Node runs of :func:`cross_check_jobs`, compared with the same jobs' core records."""
    checks = cross_check_jobs(jobs, cfg.out / "cross_check")
    node_records = fan_out(pool, checks, cfg.report, "cross-check")
    out = []
    for job in checks:
        def mine(r: dict[str, Any], job: Job = job) -> bool:
            return (r["plant"], r["controller"], r["value"], r["seed"]) == (
                job.plant, job.controller, job.value, job.seed)
        core = [r for r in runs if mine(r)]
        nodes = [r for r in node_records if mine(r)]
        check = cross_check(core, nodes)
        if not check["equal"]:
            cfg.report(f"[cross-check] {job.plant} {job.controller}: core and nodes differ "
                       f"by {max(check['max_abs_diff'].values()):.3g}")
        out.append(check)
    return out


def run_compare(cfg: CompareConfig) -> dict[str, Any]:
    """Tune, run every job, and write compare.json and the figures; returns compare.json."""
    base = _base_job(cfg)
    cfg.out.mkdir(parents=True, exist_ok=True)
    with executor(cfg.workers, cfg.scheduler) as pool:
        tuning = tune_baseline(cfg, pool, base)
        jobs = _jobs(cfg, base, (tuning["kp"], tuning["ti"]))
        pretraining = run_pretraining(cfg, pool, jobs)
        runs = fan_out(pool, jobs, cfg.report, "run")
        checks = (run_cross_check(cfg, pool, jobs, runs)
                  if cfg.cross_check and cfg.route == "core" else [])
    solve_ms = [x for r in runs for x in r.pop("solve_ms")]
    solve_cpu_ms = [x for r in runs for x in r.pop("solve_cpu_ms")]
    for r in runs:  # relative: the output directory may be moved into place afterwards
        if "bag" in r:
            r["bag"] = str(Path(r["bag"]).relative_to(cfg.out))
    result = {"runs": runs, "fronts": fronts(runs), "nmpc": nmpc_stats(solve_ms, solve_cpu_ms),
              "baseline_tuning": tuning,
              "profiles": {"evaluation": list(cfg.profiles), "training": TRAINING_PROFILE,
                           "validation": VALIDATION_PROFILE if cfg.starts > 1 else None},
              "starts": cfg.starts,
              "seeds": cfg.seeds, "noise": cfg.noise, "route": cfg.route,
              **nn_u_settings(nn_u_overrides(cfg.law, cfg.opacity_smoothing,
                                             cfg.recurrent_cap)),
              "pretrained": cfg.pretrain, "pretraining": pretraining,
              "adapting": cfg.adapt,
              "cross_check": checks}
    from diesel_ros.system.compare_report import draw_fronts

    result["figures"] = [p.name for p in draw_fronts(result, cfg.out)]
    (cfg.out / "compare.json").write_text(json.dumps(result, indent=2))
    return result


def median_metric(runs: list[dict[str, Any]], key: str) -> float:
    """Median of ``key`` over ``runs`` (for tests and tables)."""
    return float(np.median([r[key] for r in runs]))
