"""Compiled per-sample maths of the neural controller: NN_U's pass and eq. (21) (numba).

One controller sample through numpy is some forty small array operations of a
microsecond or two each, most of it call overhead for vectors of 71 elements; the
NMPC beside it solves a sample in under a millisecond, and issue 17 asks NN_U to cost at
most a twentieth of that. The kernels here do the same arithmetic in plain loops,
compiled once per installation (``cache=True``: the machine code is kept on disk beside
the module and loaded at the next start, not compiled again):

* :func:`command_kernel`: eq. (23)'s forward pass and dU/dW, written into a caller's
  buffer (:meth:`ControllerNetwork.output_and_gradient
  <diesel_ros.control.network.ControllerNetwork.output_and_gradient>` is the reference);
* :func:`eq21_kernel`: one update of :func:`~diesel_ros.control.learning.update_eq21_along`
  (Potter's square-root form, both laws, every guard) followed by the controller's
  saturation rule, the new factor written into a second buffer so that a refused update
  leaves S as it was;
* :func:`learn_and_command`: both, in one call (the controller's hot path).

The numpy functions stay the reference: the kernels agree with them to round-off
(test/control/test_control_kernels.py checks 1e-12 on random data and identical commands
along closed loops). The sums run in a different order than numpy's, so the last bits
can differ; like the numpy forms, no kernel calls BLAS, so the result does not depend on
the OpenBLAS kernel the CPU selects.

With ``DIESEL_ROS_JIT=0`` (or without numba) nothing is compiled: :data:`COMPILED` is
False and the controller runs its numpy reference instead of these functions, which
interpreted would be far slower.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from typing import Any, TypeVar, cast

import numpy as np

_F = TypeVar("_F", bound=Callable[..., Any])

#: eq21_kernel's answers: the update was installed, refused by the saturation rule, or
#: not finite (refused and counted by the controller).
INSTALLED, REFUSED, NOT_FINITE = 1, 0, -1


def _identity(fn: _F) -> _F:
    """The decorator that compiles nothing (``DIESEL_ROS_JIT=0``, or no numba)."""
    return fn


def _compiler() -> tuple[Callable[[_F], _F], Callable[[_F], _F], bool]:
    """``njit(cache=True, nogil=True)``, the same inlined at every call site, or identities.

    The second decorator (``inline="always"``: numba copies the function into each
    compiled caller) is for the small helpers a sample calls many times: called, each
    history lookup cost some 40-50 ns (its arrays' structs passed, the call made).
    Inlined here and in :mod:`.kernels_model`, they took NN_U's sample on the shipped
    model from 0.87-0.90 to 0.74-0.76 of its time before this change set (old and new
    controllers stepped alternately in one process; same bits: inlining changes no
    arithmetic). Compiling from scratch takes some 2 s longer (``make install``).
    """
    identity = _identity
    if os.environ.get("DIESEL_ROS_JIT", "1") == "0":
        return identity, identity, False
    try:
        import numba
    except ImportError:  # pragma: no cover - numba is a requirement; keep working without
        return identity, identity, False
    # a dispatcher calls like the function it compiles; its stubs say Dispatcher[_F]
    return (cast("Callable[[_F], _F]", numba.njit(cache=True, nogil=True)),
            cast("Callable[[_F], _F]", numba.njit(cache=True, nogil=True, inline="always")),
            True)


compile_kernel, compile_inlined, COMPILED = _compiler()
_compile = compile_kernel


@_compile
def command_kernel(w: np.ndarray, hidden: int, raw: np.ndarray, centre: np.ndarray,
                   inv_scale: np.ndarray, x: np.ndarray, grad: np.ndarray) -> float:
    """NN_U(raw): the unsaturated output; dU/dW into ``grad``, the normalised input into ``x``.

    ``w`` holds W1 (hidden x n_inputs, row-major), b1, w2, b2 as
    :class:`~diesel_ros.control.network.ControllerNetwork` lays it out; n_inputs is
    ``raw.shape[0]``. dU/dW1 = (w2 (1 - h^2)) x^T, dU/db1 = w2 (1 - h^2), dU/dw2 = h,
    dU/db2 = 1.
    """
    n_in = raw.shape[0]
    for j in range(n_in):
        x[j] = (raw[j] - centre[j]) * inv_scale[j]
    i1 = hidden * n_in
    i2 = i1 + hidden
    i3 = i2 + hidden
    u = 0.0
    for i in range(hidden):
        a = 0.0
        row = i * n_in
        for j in range(n_in):
            a += w[row + j] * x[j]
        hid = math.tanh(a + w[i1 + i])
        d = w[i2 + i] * (1.0 - hid * hid)
        for j in range(n_in):
            grad[row + j] = d * x[j]
        grad[i1 + i] = d
        grad[i2 + i] = hid
        u += w[i2 + i] * hid
    grad[i3] = 1.0
    return float(u + w[i3])


@_compile
def eq21_kernel(w: np.ndarray, S: np.ndarray, S_new: np.ndarray, g: np.ndarray,
                work: np.ndarray, e_y: float, c_y: float, e_z: float, c_z: float,
                eta_y: float, eta_z: float, law: np.ndarray, sat_prev: float,
                out: np.ndarray) -> int:
    """One eq. (21) update along g (Psi_y = c_y g, Psi_z = c_z g), in place on ``w``.

    The arithmetic of :func:`~diesel_ros.control.learning.update_eq21_along`: forgetting
    on S, one Potter downdate, the step P_{t-1} g gamma / den (shrunk into the robust
    law's trust regions), the step bound, the trace bound, the finiteness check. Then the
    controller's saturation rule: after a T(k-1) clipped at the upper (``sat_prev`` =
    U(k-1) - T(k-1) > 0) or lower (< 0) limit, an update is kept only if it moves U(k-1)
    back into the range.

    ``law``: [robust (0/1), weighted Hessian (0/1), forgetting, step_max, trace_max,
    output_step_max, trust_radius, project_saturated (0/1), recurrent_cap (read by
    :func:`learn_and_command`; 0 when the law is the paper's)]. ``work``: (3, n) scratch.
    ``S`` is read only; S_t is written to ``S_new`` (the caller swaps the two when the
    update is installed).

    Returns:
        INSTALLED (``w`` updated; out[0] = trace(P_t), out[1] = ||W^t - W^{t-1}||),
        REFUSED (saturation rule) or NOT_FINITE; ``w`` is unchanged unless INSTALLED.
    """
    n = w.shape[0]
    robust = law[0] != 0.0
    weighted = law[1] != 0.0 or robust
    q2 = (eta_y * c_y * c_y + eta_z * c_z * c_z) if weighted else c_y * c_y + c_z * c_z
    gamma = eta_y * e_y * c_y + eta_z * e_z * c_z
    h, Ph, step = work[0], work[1], work[2]
    src = _forget(S, S_new, law[2])
    _st_times(src, g, h)  # h = S^T g
    hh = _dot(h, h, n)
    den = 1.0 + q2 * hh
    a = 0.0
    if q2 * hh > 0.0 and math.isfinite(den):
        a = q2 / (den + math.sqrt(den))
    trace = _potter(src, S_new, h, Ph, a)
    scale = gamma / den
    if robust:
        scale *= _trust_region(scale, hh, Ph, w, law[5], law[6], law[7] != 0.0, sat_prev)
    for i in range(n):
        step[i] = Ph[i] * scale
    _bound_step(step, law[3])
    trace = _bound_trace(S_new, trace, law[4])
    if not (math.isfinite(den) and math.isfinite(trace) and _all_finite(step)):
        return NOT_FINITE
    return _install(w, step, g, sat_prev, trace, out)


@compile_inlined
def _forget(S: np.ndarray, S_new: np.ndarray, forgetting: float) -> np.ndarray:
    """S / sqrt(lambda) into S_new (returned), or S itself without forgetting."""
    if forgetting == 1.0:
        return S
    f = 1.0 / math.sqrt(forgetting)  # scaled element by element, as the reference does
    n = S.shape[0]
    for i in range(n):
        for j in range(n):
            S_new[i, j] = S[i, j] * f
    return S_new


@_compile
def _st_times(S: np.ndarray, g: np.ndarray, h: np.ndarray) -> None:
    """Set h = S^T g: rows of S scaled and added in order (no reduction: vectorisable)."""
    n = S.shape[0]
    for j in range(n):
        h[j] = 0.0
    for i in range(n):
        gi = g[i]
        for j in range(n):
            h[j] += S[i, j] * gi


@_compile
def _potter(src: np.ndarray, S_new: np.ndarray, h: np.ndarray, Ph: np.ndarray,
            a: float) -> float:
    """S_new = src (I - a h h^T) and Ph = src h; returns ||S_new||_F^2.

    Three steps, each in the order of the one loop this once was (the same bits): Ph
    whole (:func:`_rows_dot`, ``src`` may be ``S_new`` itself: every row is read before
    any is written), then per row Potter's downdate S - a (S h) h^T, a plain loop the
    compiler turns into vector instructions, and the row's squares into the four running
    sums of trace(P_t) = ||S_t||_F^2. Row by row in one loop, the CPU waited on the dot
    product's and the trace's chains of additions in turn: 5.1 us on the 71-weight NN_U
    against 3.5 us so split (one process, alternating). With a = 0 (no downdate) the
    subtraction of 0 * h leaves S as it is.
    """
    n = src.shape[0]
    t0 = t1 = t2 = t3 = 0.0
    m4 = n - n % 4
    _rows_dot(src, h, Ph)
    for i in range(n):
        aph = a * Ph[i]
        src_row, row = src[i], S_new[i]
        for j in range(n):
            row[j] = src_row[j] - aph * h[j]
        for j in range(0, m4, 4):
            t0 += row[j] * row[j]
            t1 += row[j + 1] * row[j + 1]
            t2 += row[j + 2] * row[j + 2]
            t3 += row[j + 3] * row[j + 3]
        for j in range(m4, n):
            t0 += row[j] * row[j]
    return (t0 + t1) + (t2 + t3)


@_compile
def _rows_dot(src: np.ndarray, h: np.ndarray, Ph: np.ndarray) -> None:
    """Ph[i] = _dot(src[i], h, n) for every row, two rows at a time.

    Each row's four sums are added in exactly :func:`_dot`'s order (the same bits); two
    rows in one loop give the CPU eight independent sums to overlap instead of four.
    """
    n = src.shape[0]
    m4 = n - n % 4
    i = 0
    while i + 1 < n:
        a0 = a1 = a2 = a3 = 0.0
        b0 = b1 = b2 = b3 = 0.0
        for j in range(0, m4, 4):
            a0 += src[i, j] * h[j]
            a1 += src[i, j + 1] * h[j + 1]
            a2 += src[i, j + 2] * h[j + 2]
            a3 += src[i, j + 3] * h[j + 3]
            b0 += src[i + 1, j] * h[j]
            b1 += src[i + 1, j + 1] * h[j + 1]
            b2 += src[i + 1, j + 2] * h[j + 2]
            b3 += src[i + 1, j + 3] * h[j + 3]
        for j in range(m4, n):
            a0 += src[i, j] * h[j]
            b0 += src[i + 1, j] * h[j]
        Ph[i] = (a0 + a1) + (a2 + a3)
        Ph[i + 1] = (b0 + b1) + (b2 + b3)
        i += 2
    if i < n:
        Ph[i] = _dot(src[i], h, n)


@_compile
def frobenius2(S: np.ndarray) -> float:
    """||S||_F^2 = trace(S S^T), summed in the order :func:`_potter` sums it (same bits)."""
    n = S.shape[0]
    t0 = t1 = t2 = t3 = 0.0
    m4 = n - n % 4
    for i in range(n):
        for j in range(0, m4, 4):
            t0 += S[i, j] * S[i, j]
            t1 += S[i, j + 1] * S[i, j + 1]
            t2 += S[i, j + 2] * S[i, j + 2]
            t3 += S[i, j + 3] * S[i, j + 3]
        for j in range(m4, n):
            t0 += S[i, j] * S[i, j]
    return (t0 + t1) + (t2 + t3)


@compile_inlined
def _bound_step(step: np.ndarray, step_max: float) -> None:
    """Scale ``step`` down to norm ``step_max`` when it is longer (the step bound)."""
    if step_max == math.inf:
        return
    norm = math.sqrt(_dot(step, step, step.shape[0]))
    if norm > step_max:
        shrink = step_max / norm
        for i in range(step.shape[0]):
            step[i] *= shrink


@compile_inlined
def _bound_trace(S: np.ndarray, trace: float, trace_max: float) -> float:
    """Scale S so that trace(S S^T) <= trace_max; the trace after it."""
    if not trace > trace_max:
        return trace
    shrink = math.sqrt(trace_max / trace)
    n = S.shape[0]
    for i in range(n):
        for j in range(n):
            S[i, j] *= shrink
    return trace_max


@compile_inlined
def _all_finite(v: np.ndarray) -> bool:
    ok = True
    for i in range(v.shape[0]):
        ok = ok and math.isfinite(v[i])
    return ok


@compile_inlined
def _install(w: np.ndarray, step: np.ndarray, g: np.ndarray, sat_prev: float, trace: float,
             out: np.ndarray) -> int:
    """W^t = W^{t-1} - step unless the saturation rule refuses it (eq21_kernel)."""
    n = w.shape[0]
    # W^t - W^{t-1} as the reference forms it: (w - step) - w, not -step
    moved = 0.0
    dw2 = 0.0
    for i in range(n):
        dw = (w[i] - step[i]) - w[i]
        moved += g[i] * dw
        dw2 += dw * dw
    if sat_prev != 0.0 and sat_prev * moved >= 0.0:
        return REFUSED
    for i in range(n):
        w[i] = w[i] - step[i]
    out[0] = trace
    out[1] = math.sqrt(dw2)
    return INSTALLED


@compile_inlined
def _dot(u: np.ndarray, v: np.ndarray, n: int) -> float:
    """The dot product u . v of n elements in four interleaved sums (same order on every CPU).

    One running sum is bound by the latency of an addition; four independent ones let
    the CPU overlap them. The order is written out, not left to the compiler (no
    fast-math), so every machine adds in the same order and gets the same bits.
    """
    a0 = a1 = a2 = a3 = 0.0
    m4 = n - n % 4
    for j in range(0, m4, 4):
        a0 += u[j] * v[j]
        a1 += u[j + 1] * v[j + 1]
        a2 += u[j + 2] * v[j + 2]
        a3 += u[j + 3] * v[j + 3]
    for j in range(m4, n):
        a0 += u[j] * v[j]
    return (a0 + a1) + (a2 + a3)


@_compile
def _trust_region(scale: float, hh: float, Ph: np.ndarray, w: np.ndarray,
                  output_step_max: float, trust_radius: float, project: bool,
                  saturation: float) -> float:
    """The robust law's step factor: :func:`.learning._trust_region`, compiled."""
    factor = 1.0
    du = abs(scale) * hh
    if project and saturation * scale > 0.0 and du > 0.0:
        factor = (abs(saturation) + min(du, output_step_max)) / du
    elif du > output_step_max:
        factor = output_step_max / du
    pp = _dot(Ph, Ph, Ph.shape[0])
    ww = _dot(w, w, w.shape[0])
    norm = abs(scale) * factor * math.sqrt(pp)
    radius = trust_radius * max(math.sqrt(ww), 1.0)
    if norm > radius:
        factor *= radius / norm
    return factor


@_compile
def learn_and_command(learn: bool, w: np.ndarray, S: np.ndarray, S_new: np.ndarray,
                      g: np.ndarray, work: np.ndarray, e_y: float, c_y: float, e_z: float,
                      c_z: float, eta_z: float, law: np.ndarray, sat_prev: float,
                      out: np.ndarray, hidden: int, raw: np.ndarray, centre: np.ndarray,
                      inv_scale: np.ndarray, x: np.ndarray, gx: np.ndarray, d_x: float,
                      a: float, first: bool) -> tuple[int, float]:
    """One controller sample's maths: eq. (21) for T(k-1) (when ``learn``), then NN_U.

    The update (eta_y = 1, :func:`eq21_kernel`) comes first, so the command T(k) is the
    output of the updated network, and dU(k)/dW, written over ``g``, is taken at the new
    weights, as eq. (21) needs at the next sample. With law[8] = cap > 0 (the recurrent
    gradient, :mod:`.recurrence`) ``g`` holds G(k) = dT(k)/dW instead: ``gx`` carries
    dx/dW of NN_U's opacity input (input 4) from sample to sample, ``d_x`` is
    dx(k)/dT(k-1), ``a`` the smoothing, ``first`` sample 0.

    Returns:
        (eq21_kernel's answer, or REFUSED when not ``learn``; the unsaturated output).
    """
    status = REFUSED
    if learn:
        status = eq21_kernel(w, S, S_new, g, work, e_y, c_y, e_z, c_z, 1.0, eta_z, law,
                             sat_prev, out)
    cap = law[8]
    n = g.shape[0]
    if cap > 0.0:  # Gx(k) from G(k-1), still in g
        for i in range(n):
            gx[i] = 0.0 if first else d_x * g[i] + a * gx[i]
    u = command_kernel(w, hidden, raw, centre, inv_scale, x, g)
    if cap > 0.0:
        n_in = raw.shape[0]
        i1 = hidden * n_in
        du_dx = 0.0  # dU/dx(raw input 4) = sum_i w2_i (1 - h_i^2) W1[i, 4] / scale_4
        for i in range(hidden):
            du_dx += g[i1 + i] * w[i * n_in + 4]
        du_dx *= inv_scale[4]
        n_u = 0.0
        n_t = 0.0
        for i in range(n):
            n_u += g[i] * g[i]
            g[i] += du_dx * gx[i]
            n_t += g[i] * g[i]
        n_u, n_t = math.sqrt(n_u), math.sqrt(n_t)
        if n_t > cap * n_u:
            shrink = cap * n_u / n_t
            for i in range(n):
                g[i] *= shrink
    return status, u


def law_vector(config: Any) -> np.ndarray:
    """The ``law`` array of :func:`eq21_kernel` from a :class:`.learning.LearningConfig`."""
    return np.array([1.0 if config.law == "robust" else 0.0,
                     1.0 if config.weighted_hessian else 0.0, config.forgetting,
                     config.step_max, config.trace_max, config.output_step_max,
                     config.trust_radius, 1.0 if config.project_saturated else 0.0,
                     config.recurrence_cap])


def eq21_along(w: np.ndarray, S: np.ndarray, g: np.ndarray, e_y: float, c_y: float,
               e_z: float, c_z: float, eta_y: float, eta_z: float,
               config: Any, saturation: float = 0.0
               ) -> tuple[np.ndarray, np.ndarray, float] | None:
    """:func:`eq21_kernel` with the interface of ``update_eq21_along`` (for tests).

    Allocates fresh arrays (the controller does not use this); ``w`` and ``S`` are not
    modified. With ``saturation`` != 0 the kernel's saturation rule also applies: an
    update that does not move U(k-1) back toward the range gives None.
    """
    w_new = np.array(w, dtype=float)
    S_new = np.empty_like(np.asarray(S, dtype=float))
    out = np.zeros(2)
    status = eq21_kernel(w_new, np.ascontiguousarray(S, dtype=float), S_new,
                         np.ascontiguousarray(g, dtype=float), np.empty((3, w_new.shape[0])),
                         float(e_y), float(c_y), float(e_z), float(c_z), float(eta_y),
                         float(eta_z), law_vector(config), float(saturation), out)
    if status != INSTALLED:
        return None
    return w_new, S_new, float(out[0])
