"""The identified Diesel model as CasADi expressions, for the NMPC's predictions.

Each NNOE sub-model is ``y = y_s (w2 . tanh(W1 phi_n + b1) + b2) + y_m`` with the
regressor normalised by the scaling stored in the model (``phi_n = (phi - m) / s``);
written in CasADi SX it gives exact derivatives to IPOPT at no extra modelling cost.

Time is counted relative to the controller's sample k (t = 0 is "now"): the measured
outputs are known at t <= 0, the pump positions sent at t <= -1, and the plan
T(0) .. T(H-1) is the decision. :func:`predict_symbolic` runs every sub-model in the
model's evaluation order from t = 1 to t = H, each fed the others' predictions, as
``DieselEngineModel.simulate`` does without its clips (the NMPC sees the bare networks;
the plant's clips are a safety net of the simulation, not part of the identified model).
A regressor reaching before the oldest value held takes the oldest (the engine is assumed
at rest before the history starts, as :class:`~diesel_ros.control.history.SignalHistory`
does), and a pump position after T(H-1) holds T(H-1).

The model object is duck-typed (``submodels``, ``order``, ``delay``), like the direct
model adapter, so the control package does not depend on the identification package.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import casadi as ca
import numpy as np

from .errors import ModelInterfaceError

PUMP = "pump_position"


def entries(sub: Any) -> list[tuple[str, int]]:
    """The (signal, lag) pairs of a sub-model's regressor, NNSYSID order."""
    net = sub.net
    out = [(str(sub.output), j) for j in range(1, int(net.na) + 1)]
    for name, b, k in zip(sub.inputs, net.nb, net.nk, strict=True):
        out += [(str(name), int(k) + j) for j in range(int(b))]
    return out


def net_expression(net: Any, phi: Sequence[Any]) -> Any:
    """One network evaluation, in raw units, as a CasADi expression of ``phi``.

    Uses the network's normalised weights and stored scaling, the form it was trained in.
    """
    sc = net.scaling_
    na, nb = int(net.na), [int(b) for b in net.nb]
    m = np.concatenate([np.full(na, float(sc["y_mean"])),
                        np.repeat(np.asarray(sc["u_mean"], dtype=float), nb)])
    s = np.concatenate([np.full(na, float(sc["y_std"])),
                        np.repeat(np.asarray(sc["u_std"], dtype=float), nb)])
    W1 = np.asarray(net.weights_["W1"], dtype=float)
    w2 = np.asarray(net.weights_["w2"], dtype=float)
    x = (ca.vertcat(*phi) - ca.DM(m)) / ca.DM(s)
    hidden = ca.tanh(ca.mtimes(ca.DM(W1[:, :-1]), x) + ca.DM(W1[:, -1]))
    yn = ca.dot(ca.DM(w2[:-1]), hidden) + float(w2[-1])
    return float(sc["y_std"]) * yn + float(sc["y_mean"])


class ModelLayout:
    """Which signals the predictions need, and how deep their histories go.

    Args:
        model: a ``DieselEngineModel``-like object (``submodels``, ``order``, ``delay``).
    """

    def __init__(self, model: Any):
        try:
            subs: Mapping[str, Any] = model.submodels
            self.order: list[str] = [str(n) for n in model.order]
            self.delay = int(model.delay)
            self.entries = {name: entries(sub) for name, sub in subs.items()}
            self.nets = {name: sub.net for name, sub in subs.items()}
        except (AttributeError, TypeError) as exc:
            raise ModelInterfaceError(f"not an identified model: {exc}") from None
        for name in ("speed", "opacity"):
            if name not in self.entries:
                raise ModelInterfaceError(f"the model has no {name!r} sub-model")
        if self.delay < 1:
            raise ModelInterfaceError(f"the opacity delay d must be >= 1, got {self.delay}")
        self.outputs: tuple[str, ...] = tuple(self.order)
        unknown = {s for plan in self.entries.values() for s, _ in plan
                   if s != PUMP and s not in self.entries}
        if unknown:
            raise ModelInterfaceError(f"sub-models read {sorted(unknown)}, which none produces")
        #: values kept per signal: t = 0, -1, ..., -(depth - 1) (pump: t = -1 .. -depth)
        self.depth = max(lag for plan in self.entries.values() for _, lag in plan) + 1

    def fingerprint(self) -> str:
        """A digest of the structure, weights and scaling: equal for the same model."""
        import hashlib

        h = hashlib.sha256(repr((self.order, self.delay, self.entries)).encode())
        for name in sorted(self.nets):
            net = self.nets[name]
            for arr in (net.weights_["W1"], net.weights_["w2"],
                        *(net.scaling_[k] for k in sorted(net.scaling_))):
                h.update(np.ascontiguousarray(arr, dtype=float).tobytes())
        return h.hexdigest()

    @property
    def n_history(self) -> int:
        """Length of the history vector :meth:`history_vector` builds."""
        return self.depth * (len(self.outputs) + 1)

    def history_vector(self, value: Callable[[str, int], float]) -> np.ndarray:
        """The history as one vector: ``value(signal, t)`` for t <= 0 (pump t <= -1)."""
        parts = [[value(s, -j) for j in range(self.depth)] for s in self.outputs]
        parts.append([value(PUMP, -1 - j) for j in range(self.depth)])
        return np.array([v for p in parts for v in p], dtype=float)


def predict_symbolic(layout: ModelLayout, history: Any, plan: Any, horizon: int
                     ) -> dict[str, list[Any]]:
    """Predicted outputs at t = 1 .. horizon, per signal, as CasADi expressions.

    Args:
        layout: the model's layout.
        history: a CasADi vector laid out as :meth:`ModelLayout.history_vector`.
        plan: a CasADi vector T(0) .. T(horizon - 1).
        horizon: H, samples predicted.
    """
    depth = layout.depth
    known: dict[str, dict[int, Any]] = {}
    for i, s in enumerate(layout.outputs):
        known[s] = {-j: history[i * depth + j] for j in range(depth)}
    base = len(layout.outputs) * depth
    known[PUMP] = {-1 - j: history[base + j] for j in range(depth)}
    known[PUMP].update({t: plan[t] for t in range(horizon)})

    def at(signal: str, t: int) -> Any:
        series = known[signal]
        if signal == PUMP and t > horizon - 1:
            t = horizon - 1
        return series[max(t, min(series))]

    for t in range(1, horizon + 1):
        for name in layout.order:
            phi = [at(s, t - lag) for s, lag in layout.entries[name]]
            known[name][t] = net_expression(layout.nets[name], phi)
    return {s: [known[s][t] for t in range(1, horizon + 1)] for s in layout.outputs}


def prediction_function(layout: ModelLayout, horizon: int) -> Any:
    """A CasADi Function (history, plan) -> (horizon x outputs) of the predictions."""
    hist = ca.SX.sym("history", layout.n_history)
    plan = ca.SX.sym("plan", horizon)
    pred = predict_symbolic(layout, hist, plan, horizon)
    table = ca.horzcat(*[ca.vertcat(*pred[s]) for s in layout.outputs])
    return ca.Function("predict", [hist, plan], [table])


def steady_speed_table(layout: ModelLayout, n_points: int = 21, steps: int = 400
                       ) -> tuple[np.ndarray, np.ndarray]:
    """(T grid, steady speed of the model at each T), for the feedforward start.

    Each output starts at its training mean (its network's output scaling) and the
    bare networks are iterated ``steps`` samples at constant T, in numpy.
    """
    grid = np.linspace(0.0, 1.0, n_points)
    speeds = np.empty(n_points)
    for i, T in enumerate(grid):
        hist = {s: [float(layout.nets[s].scaling_["y_mean"])] * layout.depth
                for s in layout.outputs}
        hist[PUMP] = [float(T)] * layout.depth
        for _ in range(steps):
            new: dict[str, float] = {}
            for name in layout.order:
                phi = np.array([(new[s] if s in new else hist[s][-1]) if lag == 0
                                else hist[s][-lag] for s, lag in layout.entries[name]])
                new[name] = float(layout.nets[name].predict_step(phi))
            for name, v in new.items():
                hist[name] = [*hist[name][1:], v]
        speeds[i] = hist["speed"][-1]
    return grid, speeds
