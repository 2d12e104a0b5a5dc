"""The direct model's per-sample answers, compiled: eq. (19)'s Jacobians and Op_hat(k+d-1).

:class:`~diesel_ros.control.direct_model.NeuralDirectModel` answers the controller in
Python, a few network calls per sample each costing numpy call overhead. For the nets
whose weights are plain arrays (the identified ``NNOE``'s raw-unit weights, the
surrogate's ``RegressorNet``) :func:`pack_direct_model` copies the weights and the model's
regressor plans into arrays once, and :func:`model_kernel` computes, from the
controller's history, what the reference computes: Op_hat(k+d-1), dOp_hat(k+d-1)/dT(k-1)
and dR(k)/dT(k-1), in one compiled call. Any other direct model (a test double, a user's
class) keeps the Python route: ``pack_direct_model`` returns None.

The weights are a snapshot taken when the controller is built: a model refitted in place
afterwards is not seen (the controller's model is fixed for its life, as the paper's).

:class:`RingHistory` is the controller's :class:`~diesel_ros.control.history.SignalHistory`
that also keeps its values in one array, which the kernel reads.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .direct_model import _FIXED, _MEASURED_NOW, _PRED, _PUMP_NOW, PUMP, NeuralDirectModel
from .history import SIGNALS, SignalHistory
from .kernels import _compile

_INDEX = {name: i for i, name in enumerate(SIGNALS)}


class RingHistory(SignalHistory):
    """SignalHistory whose values are mirrored in arrays a compiled kernel can read.

    ``values[s, t % depth]`` holds signal ``s`` (order of :data:`.history.SIGNALS`) at
    sample t; ``last[s]`` and ``count[s]`` are its newest sample and how many values are
    kept (0: none pushed). Every push goes through :meth:`push`, so the arrays never
    lag the deques, whoever pushes (the controller's step, its shadow step, a test).
    """

    def __init__(self, depth: int, signals: tuple[str, ...] = SIGNALS):
        super().__init__(depth, signals)
        self.values = np.zeros((len(SIGNALS), depth))
        self.last = np.zeros(len(SIGNALS), dtype=np.int64)
        self.count = np.zeros(len(SIGNALS), dtype=np.int64)

    def push(self, name: str, t: int, value: float) -> None:
        """Record ``value`` of ``name`` at sample ``t`` (samples in order), in both forms."""
        super().push(name, t, value)
        s = _INDEX[name]
        self.values[s, t % self.depth] = value
        self.last[s] = t
        c = self.count[s]
        if c < self.depth:
            self.count[s] = c + 1

    def clear(self) -> None:
        """Forget everything (a new run)."""
        super().clear()
        self.count[:] = 0


class ModelPack:
    """A direct model as arrays (:func:`pack_direct_model`); fields as :func:`model_kernel`."""

    def __init__(self, nets: tuple[np.ndarray, ...], plans: np.ndarray, horizon: np.ndarray,
                 delay: int):
        self.A, self.b, self.v, self.alin, self.c, self.sizes = nets
        self.plans = plans
        self.horizon = horizon
        self.delay = delay
        n_reg = plans.shape[1]
        self.phi = np.zeros(n_reg)
        self.grad = np.zeros(n_reg)
        self.sens = np.zeros(n_reg)
        self.pred = np.zeros((2, delay))
        self.now = np.zeros(len(SIGNALS))


def _raw_net(net: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float] | None:
    """(A, b, v, a, c) with y = v . tanh(A phi + b) + a . phi + c in raw units, or None."""
    raw = getattr(net, "_raw_weights", None)
    if callable(raw):  # diesel_ros.nnsysid.NNOE: y = w2 . tanh(W1 phi + b1) + b2
        A, b, v, c = raw()
        return (np.asarray(A, float), np.asarray(b, float), np.asarray(v, float),
                np.zeros(np.shape(A)[1]), float(c))
    if all(hasattr(net, f) for f in ("_A", "_b", "_v", "_a", "_c")):  # surrogate.RegressorNet
        return (np.asarray(net._A, float), np.asarray(net._b, float),
                np.asarray(net._v, float), np.asarray(net._a, float), float(net._c))
    return None


def pack_direct_model(model: Any) -> ModelPack | None:
    """The arrays :func:`model_kernel` needs, or None when ``model`` must stay in Python.

    Packs a :class:`NeuralDirectModel` whose sub-models' nets all have raw-unit weight
    arrays and whose one-step sensitivities never read a pump position later than T(k-1)
    (the reference would raise there; the kernel has no such path).
    """
    if type(model) is not NeuralDirectModel:
        return None
    plans = model._plans
    raws = {name: _raw_net(plan.net) for name, plan in plans.items()}
    if any(r is None for r in raws.values()) or any(name not in _INDEX for name in plans):
        return None
    for name, plan in plans.items():
        if plan.pump_lag1 and any(s == PUMP and lag < 1 for s, lag in plan.entries):
            return None
    n_sig = len(SIGNALS)
    n_reg = max(len(p.entries) for p in plans.values())
    n_hid = max(r[0].shape[0] for r in raws.values() if r is not None)
    A = np.zeros((n_sig, n_hid, n_reg))
    b, v = np.zeros((n_sig, n_hid)), np.zeros((n_sig, n_hid))
    alin, c = np.zeros((n_sig, n_reg)), np.zeros(n_sig)
    sizes = np.zeros((n_sig, 3), dtype=np.int64)  # has a sub-model, hidden units, regressors
    # per sub-model and regressor entry: signal, lag, whether it is T(t-1)
    packed = np.zeros((n_sig, n_reg, 3), dtype=np.int64)
    for name, plan in plans.items():
        s = _INDEX[name]
        r = raws[name]
        assert r is not None
        h, m = r[0].shape
        if m != len(plan.entries):
            return None
        A[s, :h, :m], b[s, :h], v[s, :h], alin[s, :m], c[s] = r
        sizes[s] = (1, h, m)
        for i, (sig, lag) in enumerate(plan.entries):
            packed[s, i] = (_INDEX[sig], lag, 1 if i in plan.pump_lag1 else 0)
    # the opacity horizon: per predicted sample, entries (signal, rel, kind, back) and
    # whether it may depend on T(k-1) (in column 0 of an extra leading entry)
    steps = model._horizon
    m_op = len(plans["opacity"].entries)
    horizon = np.zeros((max(len(steps), 1), m_op + 1, 4), dtype=np.int64)
    for j, (entries, may_depend) in enumerate(steps):
        horizon[j, 0, 0] = 1 if may_depend else 0
        for i, (sig, rel, kind, back) in enumerate(entries):
            horizon[j, i + 1] = (_INDEX[sig], rel, kind, back)
    return ModelPack((A, b, v, alin, c, sizes), packed, horizon, int(model.delay))


@_compile
def _value(values: np.ndarray, last: np.ndarray, count: np.ndarray, s: int, back: int) -> float:
    """Signal s, ``back`` samples before its newest; the oldest kept beyond the window."""
    depth = values.shape[1]
    if back < 0 or count[s] == 0:
        return math.nan  # a value from the future, or a signal never pushed
    if back < count[s]:
        return float(values[s, (last[s] - back) % depth])
    return float(values[s, (last[s] - count[s] + 1) % depth])


@_compile
def _net(A: np.ndarray, b: np.ndarray, v: np.ndarray, alin: np.ndarray, c: np.ndarray,
         sizes: np.ndarray, s: int, phi: np.ndarray, want_grad: bool,
         grad: np.ndarray) -> float:
    """Sub-model s at the raw regressor phi; d y / d phi into ``grad`` when ``want_grad``."""
    n_hid, m = sizes[s, 1], sizes[s, 2]
    if want_grad:
        for j in range(m):
            grad[j] = 0.0
    y = 0.0
    for i in range(n_hid):
        act = 0.0
        for j in range(m):
            act += A[s, i, j] * phi[j]
        hid = math.tanh(act + b[s, i])
        y += v[s, i] * hid
        if want_grad:
            d = v[s, i] * (1.0 - hid * hid)
            for j in range(m):
                grad[j] += d * A[s, i, j]
    lin = 0.0
    for j in range(m):
        lin += alin[s, j] * phi[j]
        if want_grad:
            grad[j] += alin[s, j]
    return y + lin + c[s]


@_compile
def _one_step(values: np.ndarray, last: np.ndarray, count: np.ndarray, A: np.ndarray,
              b: np.ndarray, v: np.ndarray, alin: np.ndarray, c: np.ndarray,
              sizes: np.ndarray, plans: np.ndarray, s: int, phi: np.ndarray,
              grad: np.ndarray) -> float:
    """d s(k) / d T(k-1) through s's sub-model at its measured regressor (0 if none)."""
    if sizes[s, 0] == 0:
        return 0.0
    m = sizes[s, 2]
    any_lag1 = False
    for i in range(m):
        any_lag1 = any_lag1 or plans[s, i, 2] != 0
    if not any_lag1:
        return 0.0
    k = last[s]
    for i in range(m):
        sig = plans[s, i, 0]
        phi[i] = _value(values, last, count, sig, last[sig] - (k - plans[s, i, 1]))
    _net(A, b, v, alin, c, sizes, s, phi, True, grad)
    total = 0.0
    for i in range(m):
        if plans[s, i, 2] != 0:
            total += grad[i]
    return total


@_compile
def model_kernel(values: np.ndarray, last: np.ndarray, count: np.ndarray, A: np.ndarray,
                 b: np.ndarray, v: np.ndarray, alin: np.ndarray, c: np.ndarray,
                 sizes: np.ndarray, plans: np.ndarray, horizon: np.ndarray, delay: int,
                 phi: np.ndarray, grad: np.ndarray, sens: np.ndarray, pred: np.ndarray,
                 now: np.ndarray) -> tuple[float, float, float]:
    """(Op_hat(k+d-1), dOp_hat(k+d-1)/dT(k-1), dR(k)/dT(k-1)) from the ring history.

    The arithmetic of :meth:`NeuralDirectModel.predict_opacity` and
    :meth:`~NeuralDirectModel.speed_sensitivity`: the opacity sub-model run forward d-1
    steps from the last measured opacity with the chain rule for the sensitivity, and the
    speed sub-model's one-step sensitivity. ``phi``/``grad``/``sens`` (regressor length),
    ``pred`` (2 x d) and ``now`` (one per signal) are scratch.
    """
    speed, opacity = 1, 4  # indices in SIGNALS
    d_speed = _one_step(values, last, count, A, b, v, alin, c, sizes, plans, speed, phi, grad)
    k_op = last[opacity]
    if delay == 1:
        d_op = _one_step(values, last, count, A, b, v, alin, c, sizes, plans, opacity, phi,
                         grad)
        return _value(values, last, count, opacity, 0), d_op, d_speed
    pred[0, 0] = _value(values, last, count, opacity, 0)  # Op(k), measured
    pred[1, 0] = 0.0  # its sensitivity to T(k-1)
    for s in range(now.shape[0]):
        now[s] = math.nan  # one-step sensitivities of measurements at k, when first asked
    m = sizes[opacity, 2]
    for j in range(delay - 1):
        for i in range(m):
            sig, rel, kind, back = (horizon[j, i + 1, 0], horizon[j, i + 1, 1],
                                    horizon[j, i + 1, 2], horizon[j, i + 1, 3])
            if kind == _PRED:
                phi[i] = pred[0, rel]
            else:
                phi[i] = _value(values, last, count, sig, back)
        pred[0, j + 1] = _net(A, b, v, alin, c, sizes, opacity, phi, False, grad)
        if horizon[j, 0, 0] == 0:
            pred[1, j + 1] = 0.0
            continue
        for i in range(m):  # one-step sensitivities first: they use sens as scratch
            sig = horizon[j, i + 1, 0]
            if horizon[j, i + 1, 2] == _MEASURED_NOW and math.isnan(now[sig]):
                now[sig] = _one_step(values, last, count, A, b, v, alin, c, sizes, plans,
                                     sig, sens, grad)
        nonzero = False
        for i in range(m):
            sig, rel, kind = horizon[j, i + 1, 0], horizon[j, i + 1, 1], horizon[j, i + 1, 2]
            si = 0.0
            if kind == _PUMP_NOW:
                si = 1.0
            elif kind == _PRED:
                si = pred[1, rel]
            elif kind == _MEASURED_NOW:
                si = now[sig]
            sens[i] = si
            nonzero = nonzero or si != 0.0
        if nonzero:
            _net(A, b, v, alin, c, sizes, opacity, phi, True, grad)
            total = 0.0
            for i in range(m):
                total += grad[i] * sens[i]
            pred[1, j + 1] = total
        else:
            pred[1, j + 1] = 0.0
    return pred[0, delay - 1], pred[1, delay - 1], d_speed


_ = _FIXED  # the kind left to the default branch above (a value read from the history)


def predict(pack: ModelPack, history: RingHistory) -> tuple[float, float, float]:
    """:func:`model_kernel` on ``history`` (Op_hat, dOp_hat/dT(k-1), dR/dT(k-1))."""
    result: tuple[float, float, float] = model_kernel(
        history.values, history.last, history.count, pack.A, pack.b, pack.v, pack.alin,
        pack.c, pack.sizes, pack.plans, pack.horizon, pack.delay, pack.phi, pack.grad,
        pack.sens, pack.pred, pack.now)
    return result
