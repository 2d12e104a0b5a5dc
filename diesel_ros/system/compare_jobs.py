"""One unit of work of ``diesel-ros compare``: a controller setting, trained and evaluated.

A :class:`Job` is plain data (it travels to a worker process or a Dask worker by pickle)
and :func:`run_job` is a module-level function, so any ``concurrent.futures`` executor
can run it. A job trains what needs training (NN_U, online, pass after pass on the
training profile until the pass criterion settles) and then runs every evaluation
profile with frozen weights while the recorder writes a bag; the metrics are computed
from each bag, as ``metrics.json`` does. Every job runs its loops in its own process's
ROS domain and writes its nodes' logs to a file beside its runs, so parallel workers
never cross-talk and the terminal keeps one line per finished run.

Two routes give the same figures. ``route="core"`` (the default) runs the very objects
the nodes wrap (:class:`~diesel_ros.control.NeuralController`, the baseline, the NMPC,
the plants) in :func:`diesel_ros.control.runner.run_closed_loop`, in this process, with
no ROS, no bag: about 1 s a run where the nodes take 25. ``route="nodes"`` launches the
nodes in lockstep and computes the metrics from the recorded bag; ``diesel-ros compare``
runs a cross-check job per (plant, controller) that way and compares the two
(:func:`cross_check`). Every record says which route it took.
"""

from __future__ import annotations

import contextlib
import io
import math
import os
import shutil
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from diesel_ros.system.loop import LoopSpec, at_rest, load_profile, run_loop

if TYPE_CHECKING:
    from diesel_ros.control import NeuralController
    from diesel_ros.control.nmpc import NmpcConfig

__all__ = ["KNOBS", "ROUTES", "Job", "Trained", "cross_check", "pretraining_data", "run_job",
           "start_seed"]

#: how a job runs: the ROS-free core, or the nodes with a bag (module docstring)
ROUTES = ("core", "nodes")

#: controller -> the knob its front is drawn over.
KNOBS = {"neural": "eta_op", "baseline": "lambda_min", "nmpc": "opacity_weight"}

#: lambda_min that stands for "no smoke limiter": the map never binds at any speed/boost.
NO_LIMITER = 1e-3

#: measurement noise of the physics plant (the shipped bags' sensors), seeded per run.
PHYSICS_NOISE = {"noise_speed": 5.0, "noise_intake_pressure": 1.0,
                 "noise_airflow_relative": 0.01, "noise_opacity": 0.5}


#: network seed of start j of a job of seed s: s + START_STRIDE * j, so start 0 is the
#: job's own seed and no two jobs of fewer than START_STRIDE seeds share a start
START_STRIDE = 1000


def start_seed(seed: int, j: int) -> int:
    """The network seed of start ``j`` of a job of seed ``seed`` (start 0: the seed)."""
    return int(seed) + START_STRIDE * int(j)


@dataclass(frozen=True)
class Trained:
    """What a job's NN_U training hands its evaluation runs, and what it reports.

    Both routes hand on the kept start's saved controller directory (weights and P):
    every run that goes on learning starts from it afresh, so no profile starts from what
    another one taught. The core route also hands on the trained object itself, learning
    off, which its frozen runs step as they are.
    """

    #: the kept start's controller directory: the core's ``controller/``, the nodes' last
    #: ``controller_pass<i>/``, under the kept start's own directory when there are starts
    weights: Path
    history: list[float]  #: the kept start's criterion per training pass
    #: per start: network seed, criteria, validation RMSE (:func:`_best_start` fills it)
    starts: list[dict[str, Any]] = field(default_factory=list)
    kept: int = 0  #: index of the start kept
    controller: NeuralController | None = None  #: the core's trained NN_U (nodes: None)


@dataclass(frozen=True)
class Job:
    """One (plant, controller, knob value, seed) and the profiles it runs."""

    plant: str
    controller: str
    value: float
    seed: int
    model: str
    out: str  #: this job's directory (bags, logs, trained weights)
    evaluate: tuple[tuple[str, str], ...]  #: (name, YAML path) of each evaluation profile
    train: tuple[str, str]  #: (name, YAML path) of the training profile
    delay: int = 4
    noise: bool = True  #: measurement noise on the physics plant
    gains: tuple[float, float] = (1.5e-3, 0.4)  #: the baseline's (kp, ti)
    passes: tuple[int, int, float] = (3, 6, 0.02)  #: NN_U training: min, max, tolerance
    extra: dict[str, object] = field(default_factory=dict)  #: more controller parameters
    route: str = "core"  #: "core" or "nodes" (module docstring)
    #: NN_U pre-trained by DAgger on the NMPC before its online passes (control.pretraining)
    pretrain: bool = False
    pretrain_cache: str = ""  #: directory of the cached DAgger data sets ("" = none)
    pretrain_size: tuple[int, int] = (8, 2)  #: DAgger's random profiles and rounds
    #: NN_U keeps learning by eq. (21) while it is evaluated, each profile from the trained
    #: weights and P (the node's default); False: evaluated with frozen weights
    adapt: bool = True
    #: NN_U trained from this many starts (network seeds, :func:`start_seed`); with more
    #: than one, each start runs the validation profile and the one that tracks speed best
    #: there is kept (:func:`_best_start`)
    starts: int = 1
    validation: tuple[str, str] | None = None  #: (name, YAML path): picks among the starts

    @property
    def knob(self) -> str:
        """The name of the knob this job sets."""
        return KNOBS[self.controller]

    @property
    def label(self) -> str:
        """e.g. ``physics/neural_eta_op0.5_s1``: the job's directory under the runs."""
        return f"{self.plant}/{self.controller}_{self.knob}{self.value:g}_s{self.seed}"


_PREPARED: dict[Any, Any] = {}  #: per process: "pid", "handle", ("model", path)


def _prepare_worker(log: Path) -> None:
    """Once per process: a ROS domain of its own, and fd 2 (nodes' logs) to a file.

    A forked or spawned worker inherits its parent's ROS_DOMAIN_ID: left so, two
    workers' loops would see each other's topics.
    """
    if _PREPARED.get("pid") == os.getpid():
        return
    from diesel_ros.ros_env import claim_domain_id, localhost_environment

    os.environ["ROS_DOMAIN_ID"] = str(claim_domain_id())
    localhost_environment(claim=False)
    log.parent.mkdir(parents=True, exist_ok=True)
    handle = open(log, "a")  # noqa: SIM115 - kept open for the life of the worker
    sys.stderr.flush()
    os.dup2(handle.fileno(), 2)
    _PREPARED.update(pid=os.getpid(), handle=handle)


def _spec(job: Job, profile_path: str, controller: str, **kw: Any) -> LoopSpec:
    profile = load_profile(profile_path)
    rest = at_rest(profile, controller)
    params = {**rest.pop("controller_params"), **_controller_params(job), **job.extra}
    engine: dict[str, object] = {}
    if job.noise and job.plant == "physics":
        engine = {**PHYSICS_NOISE, "noise_seed": 1000 + job.seed}
    return LoopSpec(n_samples=profile.n_samples, controller=controller, plant=job.plant,
                    model=Path(job.model), profile_file=profile_path,
                    sample_time=profile.sample_time, delay=job.delay,
                    controller_params=params, engine_params=engine, **rest, **kw)


def _controller_params(job: Job) -> dict[str, object]:
    if job.controller == "neural":
        return {"network.seed": int(job.seed)}
    if job.controller == "baseline":
        lam = NO_LIMITER if job.value == 0 else float(job.value)
        return {"kp": job.gains[0], "ti": job.gains[1], "lambda_min": lam}
    # the NMPC: lockstep and the core both run it without a wall-clock budget
    return {}


def _quiet_run(spec: LoopSpec) -> Any:
    """run_loop without its progress lines (the compare prints one line per run)."""
    with contextlib.redirect_stderr(io.StringIO()):
        return run_loop(spec)


def train_neural(job: Job) -> Trained:
    """NN_U trained through the nodes from each start; the weights' directory of the kept one."""
    return _best_start(job, _train_nodes, _run_nodes)


def _train_passes(passes: tuple[int, int, float], one_pass: Callable[[int], float]) -> list[float]:
    """Run ``one_pass(i)`` (pass i's criterion) until the criterion settles; the criteria.

    The one rule both routes train by, ``passes = (lo, hi, tol)``: at least ``lo`` passes
    and at most ``hi``, stopping after the first pass from the ``lo``-th on whose criterion
    moved by less than ``tol`` (relative) from the pass before.
    """
    lo, hi, tol = passes
    if hi < 1:
        raise ValueError(f"NN_U trains at least one pass: passes (min, max, tolerance) "
                         f"{passes} has max {hi}")
    history: list[float] = []
    for i in range(hi):
        history.append(one_pass(i))
        settled = len(history) > 1 and (
            abs(history[-1] - history[-2]) / max(abs(history[-2]), 1e-12) < tol)
        if i + 1 >= lo and settled:
            break
    return history


def _train_nodes(job: Job) -> Trained:
    """Online training through the nodes on the training profile (:func:`_train_passes`).

    Pass i starts from pass i-1's weights (the first from the pre-trained network, or
    fresh) and saves its own to ``controller_pass<i>/``; the last pass's are kept.
    """
    from diesel_ros.control import save_controller

    first: Path | None = None
    if job.pretrain:
        first = save_controller(neural_start(job), Path(job.out) / "controller_pretrained")

    def saved(i: int) -> Path:
        return Path(job.out) / f"controller_pass{i}"

    def one_pass(i: int) -> float:
        result = _quiet_run(_spec(job, job.train[1], "neural", eta_op=job.value, learning=True,
                                  weights=first if i == 0 else saved(i - 1),
                                  save_weights=saved(i)))
        return 0.5 * float(np.sum(result.criterion))

    history = _train_passes(job.passes, one_pass)
    return Trained(saved(len(history) - 1), history)


def _validation(job: Job) -> tuple[str, str]:
    if job.validation is None:
        raise ValueError(f"job {job.label} trains {job.starts} starts but names no "
                         "validation profile to choose among them")
    return job.validation


def _start_job(job: Job, j: int) -> Job:
    """Start ``j`` of ``job``: its own network seed and directory, trained once."""
    return replace(job, out=str(Path(job.out) / f"start{j}"), starts=1,
                   extra={**job.extra, "network.seed": start_seed(job.seed, j)})


def _best_start(job: Job, train_one: Callable[[Job], Trained],
                validate: Callable[[Job, str, str, Trained], dict[str, Any]]) -> Trained:
    """Train NN_U from ``job.starts`` starts; keep the one of lowest validation speed RMSE.

    Online learning from a random start is a lottery at the tails: over 10 seeds a few
    trained controllers lose the speed on profiles they never saw (transient RMSE above
    250 rpm where the median is near 100), and which ones moves with the round-off of a
    single sample. As identification restarts its fits and keeps the best on held-out
    data, each start here runs a validation profile that no evaluation uses (learning on
    or frozen, as the evaluation will), and the start that tracks speed best there is
    kept. The criterion is the speed RMSE alone: eta_Op has already set the trade
    during training, and a start that has lost the speed is what the choice must catch.
    One start (the default of a bare :class:`Job`) is the job itself, with no validation.
    ``train_one`` trains one start; ``validate`` runs it on the (name, path) profile.
    """
    if job.starts <= 1:
        trained = train_one(job)
        return replace(trained, starts=[{"network_seed": int(job.seed),
                                         "training_criterion": trained.history,
                                         "validation_speed_rmse": None}], kept=0)
    name, path = _validation(job)
    tried = []
    for j in range(job.starts):
        start = _start_job(job, j)
        trained = train_one(start)
        rmse = float(validate(start, name, path, trained)["speed_rmse"])
        tried.append((rmse if math.isfinite(rmse) else math.inf, j, trained, rmse))
    _, kept, trained, _ = min(tried, key=lambda t: (t[0], t[1]))
    report = [{"network_seed": start_seed(job.seed, j), "training_criterion": t.history,
               "validation_speed_rmse": r if math.isfinite(r) else None}
              for _, j, t, r in tried]
    return replace(trained, starts=report, kept=kept)


def _run_nodes(job: Job, name: str, path: str, trained: Trained | None) -> dict[str, Any]:
    """:func:`evaluate` from what training handed on (None: nothing trained)."""
    return evaluate(job, name, path, None if trained is None else trained.weights)


def evaluate(job: Job, name: str, path: str, weights: Path | None) -> dict[str, Any]:
    """One run of ``job`` on a profile, recorded to a bag; metrics from the bag.

    NN_U starts from the trained ``weights`` directory (and its P), frozen or, with
    ``job.adapt``, learning on.
    """
    from diesel_ros.bag import read_signals
    from diesel_ros.control import closed_loop_metrics

    bag = Path(job.out) / name / "bag"
    kw: dict[str, Any] = {"bag": bag}
    if job.controller == "neural":
        kw.update(eta_op=job.value, learning=job.adapt, weights=weights)
    elif job.controller == "nmpc":
        kw.update(opacity_weight=job.value)
    spec = _spec(job, path, job.controller, **kw)
    started = time.perf_counter()
    result = _quiet_run(spec)
    wall = time.perf_counter() - started
    profile = load_profile(path)
    sig = read_signals(bag).signals
    n = len(sig["speed"])
    record = {"speed": sig["speed"], "opacity": sig["opacity"],
              "speed_ref": profile.speed_array(n), "opacity_ref": profile.opacity_array(n)}
    metrics = closed_loop_metrics(record, profile.sample_time)
    return {"plant": job.plant, "controller": job.controller, "knob": job.knob,
            "value": float(job.value), "seed": int(job.seed), "profile": name,
            "train_profile": job.train[0] if job.controller == "neural" else None,
            **{k: float(v) for k, v in metrics.items()},
            "overshoot": overshoot(record["speed"], record["speed_ref"]),
            "samples": int(n), "wall_s": wall, "bag": str(bag), "route": "nodes",
            "solve_ms": [float(x) for x in result.solve_ms],
            "solve_cpu_ms": [float(x) for x in result.solve_cpu_ms]}


def overshoot(speed: np.ndarray, speed_ref: np.ndarray, window: int = 30) -> float:
    """Largest R - R_ref, rpm, where the reference has not come down in ``window`` samples.

    After a step down the speed is above its reference by design; only overshoot after
    a rise (or on a hold) says the governor is underdamped.
    """
    ref = np.asarray(speed_ref, dtype=float)
    over = np.asarray(speed, dtype=float) - ref
    keep = np.array([ref[k] >= ref[max(0, k - window):k + 1].max() for k in range(ref.size)])
    return float(max(0.0, over[keep].max())) if keep.any() else 0.0


def _core_plant(job: Job, profile: Any) -> Any:
    """The plant the engine node would build for ``job`` on ``profile``."""
    from diesel_ros.system.loop import pump_for_speed

    t0 = pump_for_speed(profile.speed(0), profile.sample_time)
    if job.plant == "physics":
        from diesel_ros.engine import EngineConfig, VirtualEngine

        noise: dict[str, Any] = {}
        if job.noise:
            noise = {**PHYSICS_NOISE, "noise_seed": 1000 + job.seed}
        return VirtualEngine(EngineConfig(sample_time=profile.sample_time,
                                          initial_pump_position=t0, **noise))
    from diesel_ros.identification import NeuralEnginePlant

    return NeuralEnginePlant(_model(job), profile.sample_time, t0)


def _model(job: Job) -> Any:
    """The identified model of ``job`` (loaded once per process)."""
    key = ("model", job.model)
    if key not in _PREPARED:
        from diesel_ros.identification import load_model

        _PREPARED[key] = load_model(Path(job.model))
    return _PREPARED[key]


def _core_controller(job: Job, profile: Any) -> Any:
    """The baseline or NMPC object its node would build for ``job`` on ``profile``."""
    from diesel_ros.system.loop import pump_for_speed

    t0 = pump_for_speed(profile.speed(0), profile.sample_time)
    params: dict[str, Any] = {**_controller_params(job), **job.extra}
    if job.controller == "baseline":
        from diesel_ros.control import BaselineConfig, BaselineController

        return BaselineController(BaselineConfig(sample_time=profile.sample_time,
                                                 initial_integral=t0, **params))
    from diesel_ros.control.nmpc import NmpcController

    return NmpcController(_model(job), nmpc_config(job, t0, params))


def nmpc_config(job: Job, init_command: float, params: dict[str, Any]) -> NmpcConfig:
    """The NMPC's settings for ``job``: its weight, its start, and the job's own settings.

    ``job.extra`` (``solver``, ``horizon``, ...) reaches the core route as it reaches the
    node's parameters, so both routes run the same NMPC; an unknown name is refused.
    Offline nothing waits in real time, so no wall-clock budget is taken (``max_iter``
    alone), as in the lockstep node: the result never depends on the machine's load.
    """
    from dataclasses import fields as dc_fields

    from diesel_ros.control.nmpc import NmpcConfig

    settings = {k: v for k, v in params.items() if k != "max_solve_time"}
    unknown = sorted(set(settings) - {f.name for f in dc_fields(NmpcConfig)})
    if unknown:
        raise ValueError(f"NMPC settings {unknown} of job {job.controller}/{job.value} are "
                         "not NmpcConfig fields")
    return NmpcConfig(**{"opacity_weight": float(job.value), "init_command": init_command,
                         **settings})


def neural_start(job: Job) -> Any:
    """NN_U as a neural job's training starts: fresh, or pre-trained on the NMPC.

    The network starts at the training profile's rest command (as the node's
    ``at_rest`` parameters do); with ``job.pretrain`` it is fitted to the cached DAgger
    data set of eta_Op = ``job.value`` (:mod:`diesel_ros.control.pretraining`).
    """
    from dataclasses import fields as dc_fields

    from diesel_ros.control import ControllerConfig, NeuralController
    from diesel_ros.control.direct_model import NeuralDirectModel
    from diesel_ros.control.learning import LearningConfig
    from diesel_ros.control.network import NetworkConfig
    from diesel_ros.system.loop import pump_for_speed

    profile = load_profile(job.train[1])
    t0 = pump_for_speed(profile.speed(0), profile.sample_time)
    params: dict[str, Any] = {"network.init_command": t0, **_controller_params(job),
                              **job.extra}
    groups: dict[str, dict[str, Any]] = {"network": {}, "learning": {}}
    top: dict[str, Any] = {}
    for key, value in params.items():
        head, _, name = key.partition(".")
        if name and head in groups:
            groups[head][name] = value
        else:
            top[key] = value
    known = {f.name for f in dc_fields(ControllerConfig)} - {"network", "learning"}
    unknown = set(top) - known
    if unknown:
        raise ValueError(f"unknown controller parameters for the core route: {sorted(unknown)}")
    config = ControllerConfig(network=NetworkConfig(**groups["network"]),
                              learning=LearningConfig(**groups["learning"]),
                              eta_op=float(job.value), **top)
    ctrl = NeuralController(NeuralDirectModel(_model(job)), config)
    if job.pretrain:
        from diesel_ros.control.pretraining import apply, pretrained

        apply(ctrl, pretrained(Path(job.model), float(job.value), config, profile,
                               start_pump=pump_for_speed, cfg=_pretrain_config(job),
                               cache=Path(job.pretrain_cache) if job.pretrain_cache else None))
    return ctrl


def _pretrain_config(job: Job) -> Any:
    from diesel_ros.control.pretraining import PretrainConfig

    profiles, rounds = job.pretrain_size
    return PretrainConfig(profiles=int(profiles), rounds=int(rounds))


def pretraining_data(job: Job) -> dict[str, Any]:
    """Compute (or find) the cached DAgger data set a neural job of ``job.value`` needs.

    ``diesel-ros compare`` runs one of these per eta_Op before the neural jobs, so that
    ten seeds' jobs do not all compute the same set at once.
    """
    from diesel_ros.control.controller import ControllerConfig
    from diesel_ros.control.network import NetworkConfig
    from diesel_ros.control.pretraining import pretrained
    from diesel_ros.system.loop import pump_for_speed

    started = time.perf_counter()
    net: dict[str, Any] = {k.partition(".")[2]: v for k, v in job.extra.items()
                           if k.startswith("network.")}
    config = ControllerConfig(network=NetworkConfig(**net), eta_op=float(job.value))
    result = pretrained(Path(job.model), float(job.value), config,
                        load_profile(job.train[1]), start_pump=pump_for_speed,
                        cfg=_pretrain_config(job),
                        cache=Path(job.pretrain_cache) if job.pretrain_cache else None)
    return {"eta_op": float(job.value), "samples": len(result.demos.commands),
            "fit_rms": result.fit_rms, "wall_s": time.perf_counter() - started}


def _core_neural(job: Job) -> Trained:
    """NN_U trained by the core from each start, as :func:`train_neural` does."""
    trained = _best_start(job, _core_train, _run_core)
    if job.starts > 1:
        _name_kept(job, trained)
    return trained


def _name_kept(job: Job, trained: Trained) -> None:
    """``job.out/controller``: a relative link to the kept start's controller directory.

    INTERFACE.md names that path as NN_U's trained weights, the kept start's, and users
    read it; nothing in the job does (every run reloads ``trained.weights``), so a link
    keeps the path without a copy of the directory per job.
    """
    link = Path(job.out) / "controller"
    if link.is_symlink() or link.is_file():
        link.unlink()
    elif link.exists():  # a directory from an earlier run into the same place
        shutil.rmtree(link)
    link.symlink_to(trained.weights.relative_to(Path(job.out)), target_is_directory=True)


def _core_train(job: Job) -> Trained:
    """Online training on the training profile (:func:`_train_passes`, as the nodes train).

    The trained NN_U is saved to ``controller/`` and handed on with learning off.
    """
    from diesel_ros.control import save_controller
    from diesel_ros.control.runner import run_closed_loop

    profile = load_profile(job.train[1])
    ctrl = neural_start(job)
    plant = _core_plant(job, profile)

    def one_pass(_i: int) -> float:
        run = run_closed_loop(plant, ctrl, profile)
        return 0.5 * float(np.sum(run["speed_error_sq"] + run["opacity_error_sq_weighted"]))

    history = _train_passes(job.passes, one_pass)
    weights = save_controller(ctrl, Path(job.out) / "controller")
    ctrl.learning = False
    return Trained(weights, history, controller=ctrl)


def _adapting(job: Job, weights: Path) -> NeuralController:
    """NN_U as the nodes route evaluates it with ``adapt``: reloaded, learning on.

    Reloaded from what training saved (``weights``: weights and P), once per profile, so
    no profile starts from what another one taught it, and the run is the node's bit for
    bit.
    """
    from diesel_ros.control import load_controller
    from diesel_ros.control.direct_model import NeuralDirectModel

    ctrl = load_controller(weights, NeuralDirectModel(_model(job)))
    ctrl.learning = True
    return ctrl


def _run_core(job: Job, name: str, path: str, trained: Trained | None) -> dict[str, Any]:
    """:func:`evaluate_core` of NN_U from what training handed on (None: nothing trained).

    With ``job.adapt`` NN_U is reloaded from the kept start's directory, learning on;
    frozen, the trained object itself runs.
    """
    if trained is None:
        return evaluate_core(job, name, path, None)
    if job.adapt:
        return evaluate_core(job, name, path, _adapting(job, trained.weights))
    if trained.controller is None:
        raise ValueError(f"job {job.label}: a frozen core run steps the trained NN_U, and "
                         "this training handed on only its weights' directory")
    return evaluate_core(job, name, path, trained.controller)


def evaluate_core(job: Job, name: str, path: str, controller: Any) -> dict[str, Any]:
    """One run of ``job`` on a profile through the ROS-free core; metrics from the trace.

    ``controller`` is the object to step (None: the baseline or NMPC object its node would
    build for ``job``).
    """
    from diesel_ros.control import closed_loop_metrics
    from diesel_ros.control.runner import run_closed_loop

    profile = load_profile(path)
    if controller is None:
        controller = _core_controller(job, profile)
    started = time.perf_counter()
    run = run_closed_loop(_core_plant(job, profile), controller, profile)
    wall = time.perf_counter() - started
    metrics = closed_loop_metrics(run, profile.sample_time)
    solve_ms = [float(x) for x in getattr(controller, "solve_ms", ())]
    solve_cpu_ms = [float(x) for x in getattr(controller, "solve_cpu_ms", ())]
    return {"plant": job.plant, "controller": job.controller, "knob": job.knob,
            "value": float(job.value), "seed": int(job.seed), "profile": name,
            "train_profile": job.train[0] if job.controller == "neural" else None,
            **{k: float(v) for k, v in metrics.items()},
            "overshoot": overshoot(run["speed"], run["speed_ref"]),
            "samples": len(run["speed"]), "wall_s": wall, "route": "core",
            "solve_ms": solve_ms, "solve_cpu_ms": solve_cpu_ms}


#: metrics the cross-check compares between the two routes
CHECKED = ("speed_rmse", "speed_rmse_transient", "opacity_peak", "opacity_excess",
           "overshoot")


def cross_check(core: list[dict[str, Any]], nodes: list[dict[str, Any]],
                tol: float = 1e-9) -> dict[str, Any]:
    """Compare the records of one job run both ways: max abs difference per metric."""
    if len(core) != len(nodes):
        raise ValueError(f"{len(core)} core records against {len(nodes)} node records")
    diff = {k: max(abs(a[k] - b[k]) for a, b in zip(core, nodes, strict=True))
            for k in CHECKED}
    first = core[0]
    return {"plant": first["plant"], "controller": first["controller"],
            "value": first["value"], "seed": first["seed"], "max_abs_diff": diff,
            "tolerance": tol, "equal": all(d <= tol for d in diff.values())}


def run_job(job: Job) -> list[dict[str, Any]]:
    """Train (NN_U) and evaluate on every evaluation profile; one record per profile.

    The route decides how NN_U is trained and how a profile is run (the core's objects in
    this process, or the nodes with a bag); the records are built the same way.
    """
    if job.route not in ROUTES:
        raise ValueError(f"route must be one of {ROUTES}, got {job.route!r}")
    out = Path(job.out)
    if job.route == "nodes":
        _prepare_worker(out.parents[1] / "logs" / f"worker_{os.getpid()}.log")
    out.mkdir(parents=True, exist_ok=True)
    train, run = (_core_neural, _run_core) if job.route == "core" else (train_neural,
                                                                         _run_nodes)
    trained = train(job) if job.controller == "neural" else None
    records = []
    for name, path in job.evaluate:
        rec = run(job, name, path, trained)
        if trained is not None:
            rec.update(training_passes=len(trained.history),
                       training_criterion=trained.history, training_starts=trained.starts,
                       start_kept=trained.kept, pretrained=job.pretrain, adapting=job.adapt)
        if job.controller == "baseline":
            rec.update(kp=job.gains[0], ti=job.gains[1])
        records.append(rec)
    return records


def with_out(job: Job, root: Path) -> Job:
    """The job with its directory under ``root`` (``root/<plant>/<controller>_...``)."""
    return replace(job, out=str(root / job.label))
