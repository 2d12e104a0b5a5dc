"""Pre-training NN_U offline through the identified model: DAgger on the NMPC (beyond the paper).

Online, eq. (21) sees one sample ahead through a one-sample sensitivity; the NMPC plans
1 s ahead through the same identified model. Pre-training hands NN_U the NMPC's view
once, offline, at no cost per sample:

1. the NMPC (opacity weight ``weight_per_eta`` x eta_Op) drives the identified model (the
   neural plant, so no engine time is spent) over the training profile and
   ``profiles`` seeded random step-and-ramp profiles; a shadow NN_U records its own
   inputs x(k) with the NMPC's commands as T(k) (:func:`.imitation.demonstrate`);
2. NN_U (``network.inputs: extended``: the NMPC's model state is more than eq. (23)'s
   five inputs) is fitted to the NMPC's commands (:func:`.imitation.fit_network`);
3. ``rounds`` times (DAgger): the fitted NN_U drives the model over the same profiles,
   the NMPC labels every state the student visits (told by :meth:`NmpcController.applied`
   which command the plant really got), the labels join the data set and NN_U is
   refitted. Imitating the NMPC's own trajectories alone generalises poorly: the student
   drifts to states it was never shown.

The labelled data set depends only on the model, eta_Op, the network's input layout and
this configuration, so :func:`pretrained` caches it, with the student's final weights, in
a directory keyed by a hash of all of these; a controller starts from those weights
(:func:`apply`) and eq. (21) refines them online on the plant the controller meets.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from .controller import ControllerConfig, NeuralController, ReferenceWindow
from .errors import ControlConfigError
from .imitation import (
    NMPC_WEIGHT_PER_ETA,
    Demonstrations,
    demonstrate,
    fit_network,
    random_profiles,
)

__all__ = ["PretrainConfig", "Pretrained", "apply", "dagger_round", "pretrained"]

#: bump when what a cached data set means changes (invalidates every cache entry)
CACHE_VERSION = 1


@dataclass(frozen=True)
class PretrainConfig:
    """How NN_U is pre-trained (module docstring)."""

    profiles: int = 8  #: random step-and-ramp profiles besides the training profile
    rounds: int = 2  #: DAgger rounds after the first fit
    weight_per_eta: float = NMPC_WEIGHT_PER_ETA  #: NMPC opacity weight = this x eta_Op
    profile_seed: int = 0  #: seed of the random profiles
    student_seed: int = 0  #: network seed of the student that visits states in DAgger
    ridge: float = 1e-4  #: weight ridge of the fit
    max_nfev: int = 100  #: Levenberg-Marquardt evaluations of the first fit
    refit_nfev: int = 50  #: of each later fit (warm: it starts from the last weights)

    def __post_init__(self) -> None:
        for name in ("profiles", "rounds", "profile_seed", "student_seed", "max_nfev",
                     "refit_nfev"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise ControlConfigError(f"pretraining {name} must be an int >= 0, got {v!r}")
        if self.max_nfev < 1 or self.refit_nfev < 1:
            raise ControlConfigError("pretraining max_nfev and refit_nfev must be >= 1")
        for name in ("weight_per_eta", "ridge"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and np.isfinite(v) and v >= 0):
                raise ControlConfigError(f"pretraining {name} must be finite and >= 0, got {v!r}")


def dagger_round(plant: Any, expert: Any, student: NeuralController,
                 shadow: NeuralController, profile: Any) -> Demonstrations:
    """The student drives ``plant`` over ``profile``; ``expert`` labels every state.

    ``expert`` is an NMPC-like object (``reset``, ``control``, ``applied``); ``shadow``
    (the student's configuration) records the student's inputs x(k). The student's
    weights are not changed (its learning is switched off for the run).
    """
    n = int(profile.n_samples)
    xs, ts = [], []
    learning, student.learning = student.learning, False
    try:
        expert.reset()
        student.reset()
        shadow.reset()
        y = plant.reset()
        for k in range(n):
            label = float(expert.control(k, y, profile))
            command = float(student.control(k, y, profile))
            expert.applied(command)
            refs = ReferenceWindow.from_profile(profile, k, shadow.delay)
            xs.append(shadow.shadow_step(y.speed, y.airflow, y.opacity, refs,
                                         y.intake_pressure, command))
            ts.append(min(max(label, shadow.config.pump_min), shadow.config.pump_max))
            if k + 1 < n:
                y = plant.step(command)
    finally:
        student.learning = learning
    return Demonstrations(np.array(xs), np.array(ts))


def _collect(model: Any, direct_model: Any, eta_op: float, config: ControllerConfig,
             train_profile: Any, cfg: PretrainConfig,
             start_pump: Callable[[float], float]) -> Pretrained:
    """Steps 1-3 of the module docstring (no cache), then a last fit on all the labels."""
    from diesel_ros.identification import NeuralEnginePlant

    from .nmpc import NmpcConfig, NmpcController

    profiles = [train_profile, *random_profiles(cfg.profiles, seed=cfg.profile_seed,
                                                sample_time=train_profile.sample_time)]

    def setup(profile: Any) -> tuple[Any, Any]:
        t0 = start_pump(profile.speed(0))
        plant = NeuralEnginePlant(model, profile.sample_time, t0)
        nmpc = NmpcController(model, NmpcConfig(opacity_weight=cfg.weight_per_eta * eta_op,
                                                init_command=t0))
        return plant, nmpc

    def controller(seed: int, profile: Any) -> NeuralController:
        net = replace(config.network, seed=seed, init_command=start_pump(profile.speed(0)))
        return NeuralController(direct_model, replace(config, network=net, eta_op=eta_op))

    demos: Demonstrations | None = None
    for profile in profiles:
        plant, nmpc = setup(profile)
        d = demonstrate(plant, nmpc, controller(cfg.student_seed, profile), profile)
        demos = d if demos is None else demos + d
    assert demos is not None
    student = controller(cfg.student_seed, train_profile)
    nfev = cfg.max_nfev
    for _ in range(cfg.rounds):
        fit_network(student, demos, ridge=cfg.ridge, max_nfev=nfev)
        nfev = cfg.refit_nfev
        for profile in profiles:
            plant, nmpc = setup(profile)
            demos = demos + dagger_round(plant, nmpc, student,
                                         controller(cfg.student_seed, profile), profile)
    rms = fit_network(student, demos, ridge=cfg.ridge, max_nfev=nfev)
    return Pretrained(demos, student.weights, rms)


def cache_key(model_dir: Path, eta_op: float, config: ControllerConfig, train_profile: Any,
              cfg: PretrainConfig) -> str:
    """A hash of everything the data set depends on: model files, eta_Op, inputs, profile."""
    h = hashlib.sha256()
    for f in sorted(p for p in Path(model_dir).iterdir() if p.is_file()):
        h.update(f.name.encode())
        h.update(f.read_bytes())
    net = asdict(config.network)
    net.pop("seed")  # the student's seed is cfg.student_seed; a job's own seed comes later
    net.pop("init_command")  # set from each profile's first speed
    meta = {"version": CACHE_VERSION, "eta_op": float(eta_op), "network": net,
            "pretrain": asdict(cfg), "pump": [config.pump_min, config.pump_max],
            "profile": np.asarray(train_profile.speed_array(train_profile.n_samples)).tolist(),
            "opacity": np.asarray(train_profile.opacity_array(train_profile.n_samples)).tolist()}
    h.update(json.dumps(meta, sort_keys=True).encode())
    return h.hexdigest()[:16]


@dataclass
class Pretrained:
    """A DAgger data set and the weights of the student fitted to all of it."""

    demos: Demonstrations
    weights: np.ndarray
    fit_rms: float  #: RMS of U(x_i) - T_i over the whole set, pump units


def pretrained(model_dir: Path, eta_op: float, config: ControllerConfig,
               train_profile: Any, *, start_pump: Callable[[float], float],
               cfg: PretrainConfig | None = None, cache: Path | None = None) -> Pretrained:
    """The DAgger result for ``eta_op``, from ``cache`` when it holds it, else computed.

    ``start_pump(speed)`` is the pump position a run starting at ``speed`` rpm holds
    (the plant's and the controllers' starting command, as the closed loops use).

    A computed result is written to ``cache`` (``imitation_<key>.npz``, atomically:
    several workers may share the directory).
    """
    cfg = cfg or PretrainConfig()
    if config.network.inputs != "extended":
        raise ControlConfigError("pre-training needs network.inputs: extended")
    path = None
    if cache is not None:
        key = cache_key(model_dir, eta_op, config, train_profile, cfg)
        path = Path(cache) / f"imitation_{key}.npz"
        if path.is_file():
            with np.load(path) as data:
                return Pretrained(Demonstrations(data["inputs"], data["commands"]),
                                  data["weights"], float(data["fit_rms"]))
    from diesel_ros.control.direct_model import NeuralDirectModel
    from diesel_ros.identification import load_model

    model = load_model(Path(model_dir))
    result = _collect(model, NeuralDirectModel(model), eta_op, config, train_profile, cfg,
                      start_pump)
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".{os.getpid()}.tmp.npz")
        np.savez(tmp, inputs=result.demos.inputs, commands=result.demos.commands,
                 weights=result.weights, fit_rms=result.fit_rms)
        os.replace(tmp, path)
    return result


def apply(controller: NeuralController, result: Pretrained) -> None:
    """Start ``controller`` from the pre-trained weights (P stays as it is: P0 when fresh).

    Every seed of an eta_Op starts from the same student: fitting each seed's network
    anew would cost a minute per job for the same data.

    Raises:
        ControlConfigError: the weights do not fit the controller's network.
    """
    if result.weights.shape != (controller.net.n_weights,):
        raise ControlConfigError(
            f"pre-trained weights have shape {result.weights.shape}, the network "
            f"{controller.net.n_weights} weights")
    controller.net.set_weights(result.weights)
