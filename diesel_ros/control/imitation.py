"""Pre-training NN_U offline by imitation of the NMPC (beyond the paper).

The NMPC plans 1 s ahead through the identified model; NN_U, learning online by
eq. (21), sees one sample ahead. Imitation gives NN_U what the NMPC knows without its
cost per sample: the NMPC drives a plant (the identified model, so no engine time is
spent) over the training profile and variants of it, a shadow NN_U records its own
inputs x(k) at every sample (:meth:`NeuralController.shadow_step`, with the NMPC's
commands as T(k)), and the network is fitted to the NMPC's commands by nonlinear least
squares (Levenberg-Marquardt on the analytic Jacobian). The fitted weights can start the
online learning of eq. (21), which then refines them on the plant the controller meets.

:mod:`.pretraining` builds DAgger on these pieces (imitating the NMPC's own
trajectories alone generalises poorly: the student drifts off the states it was shown),
and ``diesel-ros compare --pretrain`` and ``diesel-ros pretrain`` use it.

The NMPC's opacity weight plays eta_Op's part: :func:`nmpc_weight_for` maps one knob to
the other (w_Op = ``NMPC_WEIGHT_PER_ETA`` * eta_Op), so the eta_Op front of the
pre-trained NN_U is drawn over the same trade-off as the NMPC's.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .controller import NeuralController, ReferenceWindow
from .errors import ControlConfigError

#: w_Op of the NMPC = this * eta_Op (both weigh squared opacity errors scaled by 10 %)
NMPC_WEIGHT_PER_ETA = 3.0


def nmpc_weight_for(eta_op: float) -> float:
    """The NMPC opacity weight whose trade-off NN_U imitates at ``eta_op``."""
    return NMPC_WEIGHT_PER_ETA * float(eta_op)


@dataclass
class Demonstrations:
    """NN_U's inputs x(k) (engineering units, one row per sample) and the NMPC's T(k)."""

    inputs: np.ndarray
    commands: np.ndarray

    def __add__(self, other: Demonstrations) -> Demonstrations:
        return Demonstrations(np.vstack([self.inputs, other.inputs]),
                              np.concatenate([self.commands, other.commands]))


def demonstrate(plant: Any, expert: Any, shadow: NeuralController, profile: Any,
                seed: int | None = None) -> Demonstrations:
    """Run ``expert`` (anything with ``reset``/``control``) on ``plant`` over ``profile``.

    ``shadow`` records NN_U's inputs at every sample with the expert's command as T(k);
    its weights are not used or changed.
    """
    n = int(profile.n_samples)
    xs, ts = [], []
    expert.reset()
    shadow.reset()
    y = plant.reset(seed=seed)
    delay = shadow.delay
    for k in range(n):
        command = float(expert.control(k, y, profile))
        refs = ReferenceWindow.from_profile(profile, k, delay)
        command = min(max(command, shadow.config.pump_min), shadow.config.pump_max)
        xs.append(shadow.shadow_step(y.speed, y.airflow, y.opacity, refs, y.intake_pressure,
                                     command))
        ts.append(command)
        if k + 1 < n:
            y = plant.step(command)
    return Demonstrations(np.array(xs), np.array(ts))


def fit_network(controller: NeuralController, demos: Demonstrations, *,
                ridge: float = 1e-4, max_nfev: int = 200) -> float:
    """Fit ``controller``'s network to the demonstrations in place; returns the RMS error.

    Levenberg-Marquardt (scipy ``least_squares``) from the current weights, on the
    residuals U(x_i) - T_i and a small ridge on the weights (``ridge`` * ||w||^2) that
    keeps the tanh units out of saturation where the data do not reach.
    """
    from scipy.optimize import least_squares

    net = controller.net
    if demos.inputs.ndim != 2 or demos.inputs.shape[1] != net.n_inputs:
        raise ControlConfigError(
            f"demonstrations have {demos.inputs.shape[-1]} inputs, the network "
            f"{net.n_inputs}")
    x = net.normalise(demos.inputs)
    h, n_in = net.config.hidden, net.n_inputs
    i1, i2, i3 = h * n_in, h * n_in + h, h * n_in + 2 * h
    sq = np.sqrt(ridge)

    def parts(w: np.ndarray) -> tuple[np.ndarray, ...]:
        return w[:i1].reshape(h, n_in), w[i1:i2], w[i2:i3], w[i3:]

    def residuals(w: np.ndarray) -> np.ndarray:
        W1, b1, w2, b2 = parts(w)
        hid = np.tanh(x @ W1.T + b1)
        return np.concatenate([hid @ w2 + b2[0] - demos.commands, sq * w])

    def jacobian(w: np.ndarray) -> np.ndarray:
        W1, b1, w2, _ = parts(w)
        hid = np.tanh(x @ W1.T + b1)
        d = w2 * (1.0 - hid * hid)  # dU/db1, per sample
        J = np.hstack([(d[:, :, None] * x[:, None, :]).reshape(len(x), -1), d, hid,
                       np.ones((len(x), 1))])
        return np.vstack([J, sq * np.eye(len(w))])

    result = least_squares(residuals, net.w.copy(), jac=jacobian, method="lm",
                           max_nfev=max_nfev)
    net.set_weights(result.x)
    r = residuals(result.x)[: len(x)]
    return float(np.sqrt(np.mean(r * r)))


def random_profiles(n: int, seed: int = 0, speeds: tuple[float, float] = (1000.0, 2300.0),
                    segments: int = 6, sample_time: float = 0.1) -> list[Any]:
    """``n`` seeded profiles of random steps and ramps between ``speeds`` (rpm).

    Demonstrations on these cover the speeds, step sizes and directions an evaluation
    profile may bring, which the one training profile does not; none is an evaluation
    profile. Each holds 2 to 4 s after a step or a 1 to 3 s ramp; opacity limit 1 %.
    """
    from diesel_ros.signals.reference import ReferenceProfile

    rng = np.random.default_rng(seed)
    lo, hi = speeds
    out = []
    for _ in range(int(n)):
        segs: list[dict[str, float]] = [{"hold": 3.0}]
        for _ in range(segments):
            target = float(np.round(rng.uniform(lo, hi), -1))
            hold = float(np.round(rng.uniform(2.0, 4.0), 1))
            if rng.random() < 0.6:
                segs.append({"step": target, "hold": hold})
            else:
                segs.append({"ramp": target, "duration": float(np.round(rng.uniform(1, 3), 1)),
                             "hold": hold})
        out.append(ReferenceProfile.from_dict({
            "sample_time": sample_time, "initial_speed": float(np.round(rng.uniform(lo, hi), -1)),
            "segments": segs, "opacity": {"limit": 1.0, "transient_window": 2.0}}))
    return out
