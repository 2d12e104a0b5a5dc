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
from collections import deque
from typing import Any

import numpy as np

from diesel_ros.fixed_order import matvec

from .direct_model import KIND_FIXED as _FIXED
from .direct_model import KIND_MEASURED_NOW as _MEASURED_NOW
from .direct_model import KIND_PRED as _PRED
from .direct_model import KIND_PUMP_NOW as _PUMP_NOW
from .direct_model import PUMP, NeuralDirectModel
from .history import SIGNALS, SignalHistory
from .kernels import compile_inlined as _inline
from .kernels import compile_kernel as _compile
from .kernels import learn_and_command

#: sample_kernel's answer when a signal's newest sample is not the one before k
OUT_OF_ORDER = -2

_INDEX = {name: i for i, name in enumerate(SIGNALS)}


class RingHistory(SignalHistory):
    """:class:`SignalHistory` kept in arrays that a compiled kernel reads and writes.

    ``values[s, t % depth]`` holds signal ``s`` (order of :data:`.history.SIGNALS`) at
    sample t; ``last[s]`` and ``count[s]`` are its newest sample and how many values are
    kept (0: none pushed). The same semantics as the deques of the base class (which
    stay empty): a value older than the window reads as the oldest kept, a value from
    the future raises. The controller's compiled step pushes a sample inside its kernel,
    checking the order as :meth:`push` does; everything else goes through the methods.

    ``storage``: the arrays to keep the values in, (values of shape (signals, depth),
    int64 [last; count] of shape (2, signals)), zeroed here: the controller passes views
    of its :class:`SampleArena` so that the fused kernel finds the history there.
    """

    def __init__(self, depth: int, signals: tuple[str, ...] = SIGNALS, *,
                 storage: tuple[np.ndarray, np.ndarray] | None = None):
        super().__init__(depth, signals)
        unknown = [name for name in signals if name not in _INDEX]
        if unknown:
            raise ValueError(f"RingHistory keeps only {SIGNALS}, not {unknown}")
        self._names = frozenset(signals)
        n_sig = len(SIGNALS)
        if storage is None:
            storage = np.zeros((n_sig, depth)), np.zeros((2, n_sig), dtype=np.int64)
        values, ints = storage
        if values.shape != (n_sig, depth) or values.dtype != np.float64 \
                or ints.shape != (2, n_sig) or ints.dtype != np.int64:
            raise ValueError(f"RingHistory storage must be float64 ({n_sig}, {depth}) and "
                             f"int64 (2, {n_sig})")
        values[:] = 0.0
        ints[:] = 0
        self.values = values
        self.last, self.count = ints[0], ints[1]

    def _index(self, name: str) -> int:
        if name not in self._names:
            raise KeyError(name)
        return _INDEX[name]

    def push(self, name: str, t: int, value: float) -> None:
        """Record ``value`` of ``name`` at sample ``t`` (samples must come in order)."""
        s = self._index(name)
        count = int(self.count[s])
        if count and t != int(self.last[s]) + 1:
            raise ValueError(f"{name}: sample {t} pushed after {int(self.last[s])}")
        self.values[s, t % self.depth] = value
        self.last[s] = t
        if count < self.depth:
            self.count[s] = count + 1

    def has(self, name: str) -> bool:
        """Whether any value of ``name`` was pushed."""
        return bool(self.count[self._index(name)])

    def latest(self, name: str) -> int:
        """Sample number of the newest value of ``name``."""
        s = self._index(name)
        if not self.count[s]:
            raise KeyError(name)
        return int(self.last[s])

    def value(self, name: str, t: int) -> float:
        """Value of ``name`` at sample ``t`` <= latest; older than kept -> oldest kept."""
        s = self._index(name)
        count, last = int(self.count[s]), int(self.last[s])
        if not count:
            raise KeyError(name)
        back = last - t
        if back < 0:
            raise IndexError(f"{name}: sample {t} is in the future (latest {last})")
        return float(self.values[s, (t if back < count else last - count + 1) % self.depth])

    def buffer(self, name: str) -> deque[float]:
        """A copy of the values kept of ``name``, newest last (the base class's deque)."""
        s = self._index(name)
        count, last = int(self.count[s]), int(self.last[s])
        return deque((float(self.values[s, t % self.depth])
                      for t in range(last - count + 1, last + 1)), maxlen=self.depth)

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
        self.scratch = np.zeros((3, n_reg))  # regressor, its gradient, its sensitivities
        self.phi, self.grad, self.sens = self.scratch
        self.pred = np.zeros((2, delay))
        self.now = np.zeros(len(SIGNALS))


def _raw_net(net: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float] | None:
    """(A, b, v, a, c) with y = v . tanh(A phi + b) + a . phi + c in raw units, or None."""
    raw = getattr(net, "raw_weights", None)
    if callable(raw):  # the surrogate's RegressorNet
        A, b, v, a, c = raw()
        return (np.asarray(A, float), np.asarray(b, float), np.asarray(v, float),
                np.asarray(a, float), float(c))
    weights, scaling = getattr(net, "weights_", None), getattr(net, "scaling_", None)
    if isinstance(weights, dict) and isinstance(scaling, dict) and "W1" in weights:
        # diesel_ros.nnsysid.NNOE: phi_n = (phi - m) / s, y = y_s (w2 . [tanh(W1 [phi_n; 1]);
        # 1]) + y_m, the normalisation folded into the weights as NNOE.predict_step does
        na, nb = int(net.na), [int(b) for b in net.nb]
        m = np.concatenate([np.full(na, float(scaling["y_mean"])),
                            np.repeat(scaling["u_mean"], nb)])
        s = np.concatenate([np.full(na, float(scaling["y_std"])),
                            np.repeat(scaling["u_std"], nb)])
        W1, w2 = np.asarray(weights["W1"], float), np.asarray(weights["w2"], float)
        A = W1[:, :-1] / s
        y_s, y_m = float(scaling["y_std"]), float(scaling["y_mean"])
        return A, W1[:, -1] - matvec(A, m), y_s * w2[:-1], np.zeros(A.shape[1]), \
            y_s * float(w2[-1]) + y_m
    return None


def pack_direct_model(model: Any) -> ModelPack | None:
    """The arrays :func:`model_kernel` needs, or None when ``model`` must stay in Python.

    Packs a :class:`NeuralDirectModel` whose sub-models' nets all have raw-unit weight
    arrays and whose one-step sensitivities never read a pump position later than T(k-1)
    (the reference would raise there; the kernel has no such path).
    """
    if type(model) is not NeuralDirectModel:
        return None
    plans = model.plans
    raws = {name: _raw_net(net) for name, (_, _, net) in plans.items()}
    if any(r is None for r in raws.values()) or any(name not in _INDEX for name in plans):
        return None
    for entries, lag1, _ in plans.values():
        if lag1 and any(s == PUMP and lag < 1 for s, lag in entries):
            return None
    n_sig = len(SIGNALS)
    n_reg = max(len(entries) for entries, _, _ in plans.values())
    n_hid = max(r[0].shape[0] for r in raws.values() if r is not None)
    A = np.zeros((n_sig, n_hid, n_reg))
    b, v = np.zeros((n_sig, n_hid)), np.zeros((n_sig, n_hid))
    alin, c = np.zeros((n_sig, n_reg)), np.zeros(n_sig)
    sizes = np.zeros((n_sig, 3), dtype=np.int64)  # has a sub-model, hidden units, regressors
    # per sub-model and regressor entry: signal, lag, whether it is T(t-1)
    packed = np.zeros((n_sig, n_reg, 3), dtype=np.int64)
    for name, (entries, lag1, _) in plans.items():
        s = _INDEX[name]
        r = raws[name]
        assert r is not None
        h, m = r[0].shape
        if m != len(entries):
            return None
        A[s, :h, :m], b[s, :h], v[s, :h], alin[s, :m], c[s] = r
        sizes[s] = (1, h, m)
        for i, (sig, lag) in enumerate(entries):
            packed[s, i] = (_INDEX[sig], lag, 1 if i in lag1 else 0)
    # the opacity horizon: per predicted sample, entries (signal, rel, kind, back) and
    # whether it may depend on T(k-1) (in column 0 of an extra leading entry)
    steps = model.horizon
    m_op = len(plans["opacity"][0])
    horizon = np.zeros((max(len(steps), 1), m_op + 1, 4), dtype=np.int64)
    for j, (step_entries, may_depend) in enumerate(steps):
        horizon[j, 0, 0] = 1 if may_depend else 0
        for i, (sig, rel, kind, back) in enumerate(step_entries):
            horizon[j, i + 1] = (_INDEX[sig], rel, kind, back)
    return ModelPack((A, b, v, alin, c, sizes), packed, horizon, int(model.delay))


_PUMP, _SPEED, _PRESSURE, _AIRFLOW, _OPACITY = (
    _INDEX[name] for name in ("pump_position", "speed", "intake_pressure", "airflow", "opacity"))

# Inside the kernels the history travels as ring = (values, last, count) and the packed
# nets as nets = (A, b, v, alin, c, sizes): tuples cost nothing in compiled code.


@_inline
def _value(ring: Any, s: int, back: int) -> float:
    """Signal s, ``back`` samples before its newest; the oldest kept beyond the window."""
    values, last, count = ring
    depth = values.shape[1]
    if back < 0 or count[s] == 0:
        return math.nan  # a value from the future, or a signal never pushed
    if back < count[s]:
        return float(values[s, (last[s] - back) % depth])
    return float(values[s, (last[s] - count[s] + 1) % depth])


@_inline
def _net(nets: Any, s: int, phi: np.ndarray, want_grad: bool, grad: np.ndarray) -> float:
    """Sub-model s at the raw regressor phi; d y / d phi into ``grad`` when ``want_grad``."""
    A, b, v, alin, c, sizes = nets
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
    return float(y + lin + c[s])


@_inline
def _one_step(ring: Any, nets: Any, plans: np.ndarray, s: int, phi: np.ndarray,
              grad: np.ndarray) -> float:
    """The sensitivity d s(k) / d T(k-1) through s's sub-model at its measured regressor.

    0 where s has no sub-model or its regressor has no T(t-1).
    """
    sizes = nets[5]
    last = ring[1]
    m = sizes[s, 2]
    if sizes[s, 0] == 0 or plans[s, :m, 2].sum() == 0:
        return 0.0
    k = last[s]
    for i in range(m):
        sig = plans[s, i, 0]
        phi[i] = _value(ring, sig, last[sig] - (k - plans[s, i, 1]))
    _net(nets, s, phi, True, grad)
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
    ring = (values, last, count)
    nets = (A, b, v, alin, c, sizes)
    d_speed = _one_step(ring, nets, plans, _SPEED, phi, grad)
    if delay == 1:
        d_op = _one_step(ring, nets, plans, _OPACITY, phi, grad)
        return _value(ring, _OPACITY, 0), d_op, d_speed
    pred[0, 0] = _value(ring, _OPACITY, 0)  # Op(k), measured
    pred[1, 0] = 0.0  # its sensitivity to T(k-1)
    now[:] = math.nan  # one-step sensitivities of measurements at k, when first asked
    for j in range(delay - 1):
        _horizon_step(ring, nets, plans, horizon[j], j, phi, grad, sens, pred, now)
    return pred[0, delay - 1], pred[1, delay - 1], d_speed


@_inline
def _chain(plan: np.ndarray, pred: np.ndarray, now: np.ndarray, sens: np.ndarray) -> bool:
    """Fill ``sens`` with d regressor / d T(k-1) (chain rule); whether any is non-zero."""
    nonzero = False
    for i in range(plan.shape[0] - 1):
        kind = plan[i + 1, 2]
        si = 0.0
        if kind == _PUMP_NOW:
            si = 1.0
        elif kind == _PRED:
            si = pred[1, plan[i + 1, 1]]
        elif kind == _MEASURED_NOW:
            si = now[plan[i + 1, 0]]
        sens[i] = si
        nonzero = nonzero or si != 0.0
    return nonzero


@_inline
def _horizon_step(ring: Any, nets: Any, plans: np.ndarray, plan: np.ndarray, j: int,
                  phi: np.ndarray, grad: np.ndarray, sens: np.ndarray, pred: np.ndarray,
                  now: np.ndarray) -> None:
    """Op_hat(k+j+1) and its sensitivity into pred[:, j + 1] (``plan``: horizon[j])."""
    m = plan.shape[0] - 1
    for i in range(m):
        sig, rel, kind, back = plan[i + 1, 0], plan[i + 1, 1], plan[i + 1, 2], plan[i + 1, 3]
        phi[i] = pred[0, rel] if kind == _PRED else _value(ring, sig, back)
    pred[0, j + 1] = _net(nets, _OPACITY, phi, False, grad)
    pred[1, j + 1] = 0.0
    if plan[0, 0] == 0:  # nothing in this regressor depends on T(k-1)
        return
    for i in range(m):  # one-step sensitivities first: they use sens as scratch
        sig = plan[i + 1, 0]
        if plan[i + 1, 2] == _MEASURED_NOW and math.isnan(now[sig]):
            now[sig] = _one_step(ring, nets, plans, sig, sens, grad)
    nonzero = _chain(plan, pred, now, sens)
    if nonzero:
        _net(nets, _OPACITY, phi, True, grad)
        total = 0.0
        for i in range(m):
            total += grad[i] * sens[i]
        pred[1, j + 1] = total


_ = _FIXED  # the kind left to the default branch above (a value read from the history)

# consts of sample_kernel, in this order
(C_INV_SPEED, C_INV_OPACITY, C_EXCESS, C_EXTENDED, C_INIT_COMMAND, C_PRESSURE_CENTRE,
 C_PUMP_MIN, C_PUMP_MAX, C_OPACITY_SMOOTHING) = range(9)
N_CONSTS = 9  #: length of sample_kernel's consts


@_inline
def _push(values: np.ndarray, last: np.ndarray, count: np.ndarray, s: int, t: int,
          value: float) -> None:
    """RingHistory.push without its order check (the caller checked)."""
    values[s, t % values.shape[1]] = value
    last[s] = t
    if count[s] < values.shape[1]:
        count[s] += 1


@_inline
def _in_order(last: np.ndarray, count: np.ndarray, s: int, t: int) -> bool:
    return bool(count[s] == 0 or last[s] + 1 == t)


# The arena: every array of the fused sample in one float64 and one int64 buffer. A numba
# dispatcher spends some 0.1 us unboxing each array argument: sample_kernel once took 30
# arrays (3 us of a 12 us sample); it now takes the two buffers and NN_U's weights, and
# takes its views back out of them from the header, which costs nothing compiled.

#: the float64 fields of a :class:`SampleArena`, in the order of their header entries
FLOAT_FIELDS = ("values", "A", "b", "v", "alin", "c", "scratch", "pred", "now", "consts",
                "law", "S", "grad", "work", "out", "rawx", "centre", "inv_scale", "recur")
#: the int64 fields (the ring's newest sample and count: ``ring`` = [last; count])
INT_FIELDS = ("ring", "sizes", "plans", "horizon")
(_F_VALUES, _F_A, _F_B, _F_V, _F_ALIN, _F_C, _F_SCRATCH, _F_PRED, _F_NOW, _F_CONSTS, _F_LAW,
 _F_S, _F_GRAD, _F_WORK, _F_OUT, _F_RAWX, _F_CENTRE, _F_INV_SCALE, _F_RECUR) = range(
    len(FLOAT_FIELDS))
(_I_RING, _I_SIZES, _I_PLANS, _I_HORIZON) = range(len(FLOAT_FIELDS),
                                                  len(FLOAT_FIELDS) + len(INT_FIELDS))
_ENTRY = 4  # header entry per field: offset, then up to three dimensions
#: int scalars after the header: the opacity delay d and NN_U's hidden units
I_DELAY = _ENTRY * (len(FLOAT_FIELDS) + len(INT_FIELDS))
I_HIDDEN = I_DELAY + 1
_HEADER = I_HIDDEN + 1


class SampleArena:
    """The two buffers :func:`sample_kernel` reads its arrays from, and views into them.

    ``shapes`` gives each field of :data:`FLOAT_FIELDS` and :data:`INT_FIELDS` its
    shape (at most three dimensions); the buffers are laid out once, the header of the
    int buffer holding each field's offset and dimensions, and ``view(name)`` is the
    field as a numpy array sharing the buffer (the controller keeps these views, so what
    it writes is what the kernel reads).
    """

    def __init__(self, shapes: dict[str, tuple[int, ...]]):
        missing = set(FLOAT_FIELDS + INT_FIELDS) - set(shapes)
        if missing:
            raise ValueError(f"SampleArena needs the shapes of {sorted(missing)}")
        self._shapes = shapes
        f_size = sum(math.prod(shapes[name]) for name in FLOAT_FIELDS)
        i_size = _HEADER + sum(math.prod(shapes[name]) for name in INT_FIELDS)
        self.floats = np.zeros(f_size)
        self.ints = np.zeros(i_size, dtype=np.int64)
        self._offsets: dict[str, int] = {}
        offset = 0
        for slot, name in enumerate(FLOAT_FIELDS):
            offset = self._lay_out(slot, name, offset)
        offset = _HEADER
        for slot, name in enumerate(INT_FIELDS, start=len(FLOAT_FIELDS)):
            offset = self._lay_out(slot, name, offset)

    def _lay_out(self, slot: int, name: str, offset: int) -> int:
        shape = self._shapes[name]
        if not 1 <= len(shape) <= 3:
            raise ValueError(f"{name}: shape {shape} is not of 1 to 3 dimensions")
        self.ints[_ENTRY * slot] = offset
        self.ints[_ENTRY * slot + 1:_ENTRY * slot + 1 + len(shape)] = shape
        self._offsets[name] = offset
        return offset + math.prod(shape)

    def view(self, name: str) -> np.ndarray:
        """Field ``name`` as an array of its shape, sharing the arena's buffer."""
        shape = self._shapes[name]
        buf = self.floats if name in FLOAT_FIELDS else self.ints
        offset = self._offsets[name]
        return buf[offset:offset + math.prod(shape)].reshape(shape)


@_inline
def _v1(buf: np.ndarray, ints: np.ndarray, slot: int) -> np.ndarray:
    o = ints[_ENTRY * slot]
    return buf[o:o + ints[_ENTRY * slot + 1]]


@_inline
def _v2(buf: np.ndarray, ints: np.ndarray, slot: int) -> np.ndarray:
    o, d0, d1 = ints[_ENTRY * slot], ints[_ENTRY * slot + 1], ints[_ENTRY * slot + 2]
    return buf[o:o + d0 * d1].reshape((d0, d1))


@_inline
def _v3(buf: np.ndarray, ints: np.ndarray, slot: int) -> np.ndarray:
    e = _ENTRY * slot
    o, d0, d1, d2 = ints[e], ints[e + 1], ints[e + 2], ints[e + 3]
    return buf[o:o + d0 * d1 * d2].reshape((d0, d1, d2))


@_compile
def sample_kernel(floats: np.ndarray, ints: np.ndarray, w: np.ndarray, k: int,
                  speed: float, airflow: float, opacity: float, pressure: float,
                  has_pressure: bool, learning: bool, r_speed: float, r_speed_next: float,
                  r_opacity: float, r_opacity_next: float, eta_z: float, sat_prev: float,
                  slot: int) -> tuple[int, float, float, float, float, float, float, float, int]:
    """One whole controller sample k (NeuralController.step after its input checks).

    Every array but NN_U's weights ``w`` comes out of the :class:`SampleArena` buffers
    ``floats``/``ints``. Records the measurements in the ring history, asks the direct
    model (:func:`model_kernel`), forms the errors and Jacobians of eq. (19) (normalised
    by the network's scales, the excess-only opacity penalty), runs eq. (21) with the
    saturation rule and NN_U (:func:`.kernels.learn_and_command`, which also carries the
    recurrent gradient in the field ``recur``), all as the controller's numpy reference
    does, and records T(k), the output clipped to the pump range. The field ``S`` holds
    two factors: S = S[slot] is read, S_t written to S[1 - slot], which the caller makes
    the current one when the update is installed.

    Returns:
        (status, U(k) unsaturated, T(k), Op_hat(k+d-1), dOp_hat/dT(k-1), dR(k)/dT(k-1),
        e_y, e_z, model faults at this sample); status is eq21_kernel's answer, REFUSED when
        nothing was learned, or OUT_OF_ORDER (nothing changed) when a signal's newest
        sample is not k-1.
    """
    values = _v2(floats, ints, _F_VALUES)
    ring_ints = _v2(ints, ints, _I_RING)
    last, count = ring_ints[0], ring_ints[1]
    ring = (values, last, count)
    if not _record(ring, k, speed, airflow, opacity, pressure, has_pressure):
        return OUT_OF_ORDER, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0
    consts = _v1(floats, ints, _F_CONSTS)
    op_hat, d_op, d_speed = opacity, 0.0, 0.0
    faults = 0
    if k > 0:
        mscr = _v2(floats, ints, _F_SCRATCH)
        op_hat, d_op, d_speed = model_kernel(
            values, last, count, _v3(floats, ints, _F_A), _v2(floats, ints, _F_B),
            _v2(floats, ints, _F_V), _v2(floats, ints, _F_ALIN), _v1(floats, ints, _F_C),
            _v2(ints, ints, _I_SIZES), _v3(ints, ints, _I_PLANS),
            _v3(ints, ints, _I_HORIZON), ints[I_DELAY], mscr[0], mscr[1], mscr[2],
            _v2(floats, ints, _F_PRED), _v1(floats, ints, _F_NOW))
        if not (math.isfinite(op_hat) and math.isfinite(d_op)):
            faults += 1
            op_hat, d_op = opacity, 0.0
    learn = learning and k > 0
    rawx = _v2(floats, ints, _F_RAWX)
    raw = rawx[0]
    # x(k), the smoothed prediction NN_U reads and the opacity term is on (raw[4] holds
    # x(k-1)); NeuralController._smoothed_opacity is the same rule
    a = consts[C_OPACITY_SMOOTHING]
    x_op, d_x = op_hat, d_op
    if k > 0 and a != 0.0:
        x_op, d_x = (1.0 - a) * op_hat + a * raw[4], (1.0 - a) * d_op
    e_y = e_z = c_y = c_z = 0.0
    if learn:
        if not math.isfinite(d_speed):
            faults += 1
        e_y, c_y, e_z, c_z = _errors(speed, x_op, d_speed, d_x, r_speed, r_opacity, consts)
    if not learn or not math.isfinite(d_speed):
        d_speed = 0.0
    _inputs(ring, k, raw, speed, airflow, x_op, r_speed_next, r_opacity_next, consts)
    S_pair = _v3(floats, ints, _F_S)
    status, u = learn_and_command(
        learn, w, S_pair[slot], S_pair[1 - slot], _v1(floats, ints, _F_GRAD),
        _v2(floats, ints, _F_WORK), e_y, c_y, e_z, c_z, eta_z, _v1(floats, ints, _F_LAW),
        sat_prev, _v1(floats, ints, _F_OUT), ints[I_HIDDEN], raw,
        _v1(floats, ints, _F_CENTRE), _v1(floats, ints, _F_INV_SCALE), rawx[1],
        _v1(floats, ints, _F_RECUR), d_x, a, k == 0)
    command = min(max(u, consts[C_PUMP_MIN]), consts[C_PUMP_MAX])
    _push(values, last, count, _PUMP, k, command)  # T(k), held over [k, k+1]
    return status, u, command, op_hat, d_op, d_speed, e_y, e_z, faults


@_inline
def _record(ring: Any, k: int, speed: float, airflow: float, opacity: float,
            pressure: float, has_pressure: bool) -> bool:
    """Push the measurements of sample k; False (nothing pushed) when k is out of order."""
    values, last, count = ring
    if not (_in_order(last, count, _SPEED, k) and _in_order(last, count, _AIRFLOW, k)
            and _in_order(last, count, _OPACITY, k)
            and (not has_pressure or _in_order(last, count, _PRESSURE, k))
            and _in_order(last, count, _PUMP, k)):  # T(k-1) is the newest pump position
        return False
    _push(values, last, count, _SPEED, k, speed)
    _push(values, last, count, _AIRFLOW, k, airflow)
    _push(values, last, count, _OPACITY, k, opacity)
    if has_pressure:
        _push(values, last, count, _PRESSURE, k, pressure)
    return True


@_inline
def _errors(speed: float, op_hat: float, d_speed: float, d_op: float, r_speed: float,
            r_opacity: float, consts: np.ndarray) -> tuple[float, float, float, float]:
    """(e_y, c_y, e_z, c_z): normalised errors and Jacobian factors (Psi = c g), eq. (19).

    A non-finite dR/dT(k-1) (a model fault, counted by the caller) counts as 0.
    """
    inv_speed, inv_opacity = consts[C_INV_SPEED], consts[C_INV_OPACITY]
    e_y = (r_speed - speed) * inv_speed
    e_z = (r_opacity - op_hat) * inv_opacity
    if consts[C_EXCESS] != 0.0 and e_z > 0.0:
        e_z = 0.0
    c_y = -(d_speed if math.isfinite(d_speed) else 0.0) * inv_speed
    return e_y, c_y, e_z, -d_op * inv_opacity


@_inline
def _inputs(ring: Any, k: int, raw: np.ndarray, speed: float, airflow: float,
            x_op: float, r_speed_next: float, r_opacity_next: float,
            consts: np.ndarray) -> None:
    """NN_U's inputs x(k) of eq. (23) in engineering units (and the extended three).

    ``x_op`` is the (smoothed) opacity prediction; raw[4] keeps it as the next sample's
    smoothing state.
    """
    last, count = ring[1], ring[2]
    raw[0] = r_speed_next
    raw[1] = speed
    raw[2] = _value(ring, _SPEED, 1)  # R(k-1); R(0) itself at k = 0
    raw[3] = r_opacity_next
    raw[4] = x_op
    if consts[C_EXTENDED] != 0.0:
        raw[5] = airflow
        has_p = count[_PRESSURE] > 0 and last[_PRESSURE] == k
        raw[6] = _value(ring, _PRESSURE, 0) if has_p else consts[C_PRESSURE_CENTRE]
        raw[7] = _value(ring, _PUMP, 0) if k > 0 else consts[C_INIT_COMMAND]


def predict(pack: ModelPack, history: RingHistory) -> tuple[float, float, float]:
    """:func:`model_kernel` on ``history`` (Op_hat, dOp_hat/dT(k-1), dR/dT(k-1))."""
    result: tuple[float, float, float] = model_kernel(
        history.values, history.last, history.count, pack.A, pack.b, pack.v, pack.alin,
        pack.c, pack.sizes, pack.plans, pack.horizon, pack.delay, pack.phi, pack.grad,
        pack.sens, pack.pred, pack.now)
    return result
