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
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from diesel_ros.system.loop import LoopSpec, at_rest, load_profile, run_loop

if TYPE_CHECKING:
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
    """What a job's NN_U training hands its evaluation runs, and what it reports."""

    controller: Any  #: the core's trained controller, or the nodes' weights directory
    history: list[float]  #: the kept start's criterion per training pass
    starts: list[dict[str, Any]]  #: per start: network seed, criteria, validation RMSE
    kept: int  #: index of the start kept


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
    return _best_start(job, _train_nodes, lambda start, weights: evaluate(
        start, _validation(start)[0], _validation(start)[1], weights))


def _train_nodes(job: Job) -> tuple[Path | None, list[float]]:
    """Online training on the training profile until the pass criterion settles.

    Returns the trained weights' directory and the criterion of each pass.
    """
    from diesel_ros.control import save_controller

    lo, hi, tol = job.passes
    weights: Path | None = None
    if job.pretrain:
        weights = save_controller(neural_start(job), Path(job.out) / "controller_pretrained")
    history: list[float] = []
    for i in range(hi):
        save = Path(job.out) / f"controller_pass{i}"
        result = _quiet_run(_spec(job, job.train[1], "neural", eta_op=job.value, learning=True,
                                  weights=weights, save_weights=save))
        history.append(0.5 * float(np.sum(result.criterion)))
        weights = save
        settled = len(history) > 1 and (
            abs(history[-1] - history[-2]) / max(abs(history[-2]), 1e-12) < tol)
        if i + 1 >= lo and settled:
            break
    return weights, history


def _validation(job: Job) -> tuple[str, str]:
    if job.validation is None:
        raise ValueError(f"job {job.label} trains {job.starts} starts but names no "
                         "validation profile to choose among them")
    return job.validation


def _start_job(job: Job, j: int) -> Job:
    """Start ``j`` of ``job``: its own network seed and directory, trained once."""
    return replace(job, out=str(Path(job.out) / f"start{j}"), starts=1,
                   extra={**job.extra, "network.seed": start_seed(job.seed, j)})


def _best_start(job: Job, train_one: Any, validate: Any) -> Trained:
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
    """
    if job.starts <= 1:
        trained, history = train_one(job)
        return Trained(trained, history, [{"network_seed": int(job.seed),
                                           "training_criterion": history,
                                           "validation_speed_rmse": None}], 0)
    _validation(job)
    tried = []
    for j in range(job.starts):
        start = _start_job(job, j)
        trained, history = train_one(start)
        rmse = float(validate(start, trained)["speed_rmse"])
        tried.append((rmse if math.isfinite(rmse) else math.inf, j, trained, history, rmse))
    _, kept, trained, history, _ = min(tried, key=lambda t: (t[0], t[1]))
    report = [{"network_seed": start_seed(job.seed, j), "training_criterion": h,
               "validation_speed_rmse": r if math.isfinite(r) else None}
              for _, j, _, h, r in tried]
    return Trained(trained, history, report, kept)


def evaluate(job: Job, name: str, path: str, weights: Any) -> dict[str, Any]:
    """One run of ``job`` on a profile, recorded to a bag; metrics from the bag.

    NN_U starts from the trained ``weights`` (and their P), frozen or, with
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
    """NN_U trained by the core from each start, as :func:`train_neural` does.

    The kept start's controller is copied to ``job.out/controller``, where the
    evaluations that go on learning reload it from.
    """
    trained = _best_start(job, _core_train, lambda start, ctrl: evaluate_core(
        start, _validation(start)[0], _validation(start)[1], ctrl))
    if job.starts > 1:
        kept = Path(job.out) / f"start{trained.kept}" / "controller"
        shutil.copytree(kept, Path(job.out) / "controller", dirs_exist_ok=True)
    return trained


def _core_train(job: Job) -> tuple[Any, list[float]]:
    """Online training on the training profile, pass after pass (as :func:`_train_nodes`)."""
    from diesel_ros.control import save_controller
    from diesel_ros.control.runner import run_closed_loop

    profile = load_profile(job.train[1])
    ctrl = neural_start(job)
    plant = _core_plant(job, profile)
    lo, hi, tol = job.passes
    history: list[float] = []
    for i in range(hi):
        run = run_closed_loop(plant, ctrl, profile)
        history.append(0.5 * float(np.sum(run["speed_error_sq"]
                                          + run["opacity_error_sq_weighted"])))
        settled = len(history) > 1 and (
            abs(history[-1] - history[-2]) / max(abs(history[-2]), 1e-12) < tol)
        if i + 1 >= lo and settled:
            break
    save_controller(ctrl, Path(job.out) / "controller")
    ctrl.learning = False
    return ctrl, history


def _adapting(job: Job) -> Any:
    """NN_U as the nodes route evaluates it with ``adapt``: reloaded, learning on.

    Reloaded from what training saved (weights and P), once per profile, so no profile
    starts from what another one taught it, and the run is the node's bit for bit.
    """
    from diesel_ros.control import load_controller
    from diesel_ros.control.direct_model import NeuralDirectModel

    ctrl = load_controller(Path(job.out) / "controller", NeuralDirectModel(_model(job)))
    ctrl.learning = True
    return ctrl


def evaluate_core(job: Job, name: str, path: str, controller: Any) -> dict[str, Any]:
    """One run of ``job`` on a profile through the ROS-free core; metrics from the trace."""
    from diesel_ros.control import closed_loop_metrics
    from diesel_ros.control.runner import run_closed_loop

    profile = load_profile(path)
    if controller is None:
        controller = _core_controller(job, profile)
    elif job.adapt and job.controller == "neural":
        controller = _adapting(job)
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
    train, run = (_core_neural, evaluate_core) if job.route == "core" else (train_neural,
                                                                             evaluate)
    trained = train(job) if job.controller == "neural" else None
    records = []
    for name, path in job.evaluate:
        rec = run(job, name, path, None if trained is None else trained.controller)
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
