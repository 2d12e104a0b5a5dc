"""The sequential inner loops of output-error simulation, kept as small as possible.

Simulating an OE model is inherently sequential (each output feeds the next regressor),
so this is the only code that runs once per sample. All terms that do not depend on
past outputs are computed beforehand, vectorised, into ``C[t, j]`` (input part plus bias
of hidden unit j), and the loop only adds ``sum_k Wy[j, k] yhat(t-k)``, applies tanh and
sums the output layer. Plain Python floats beat per-sample numpy calls for networks this
small (measured: 1.3 us against 2.3 us per sample with 8 units and na = 2; torch 26 us).

A fit runs the same loop compiled by numba (:func:`compiled_recursion`: about 15 us for
NNSYSID's case of 1 000 samples and 5 units, where the loop in Python takes 1.3 ms and the
Newton trajectory solve of :mod:`.problems` about 1 ms). It makes the same operations in
the same order as :func:`simulate_recursion` (no fast-math, so no fused multiply-adds),
and gives the same bits (test/identification/test_nnoe.py checks). Compilation waits
for the first fit (numba's import is a quarter of a second a plain ``simulate`` does not
need) and is kept on disk (``cache=True``; ``make install`` warms it).
"""

from __future__ import annotations

import functools
import math
import os
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np


def simulate_recursion(
    C: np.ndarray,
    Wy: np.ndarray,
    w_out: np.ndarray,
    b_out: float,
    y_init: Sequence[float] | np.ndarray,
) -> np.ndarray:
    """Run ``yhat(t) = w_out . tanh(C[t] + Wy [yhat(t-1) .. yhat(t-na)]) + b_out``.

    Args:
        C: (M x H) precomputed input part of the hidden pre-activations.
        Wy: (H x na) weights of the past outputs.
        w_out: (H,) output weights.
        b_out: the output bias.
        y_init: the na outputs before the first row, most recent first.

    Returns:
        (M,) the simulated outputs.
    """
    na = Wy.shape[1]
    rows = C.tolist()
    w = w_out.tolist()
    if na == 1:
        out = _first_order(rows, Wy[:, 0].tolist(), w, b_out, float(y_init[0]))
    elif na == 2:
        y12 = (float(y_init[0]), float(y_init[1]))
        out = _second_order(rows, Wy[:, 0].tolist(), Wy[:, 1].tolist(), w, b_out, y12)
    else:
        out = _any_order(rows, Wy.tolist(), w, b_out, [float(v) for v in y_init[:na]])
    return np.asarray(out)


def _first_order(
    rows: list[list[float]], w1: list[float], w: list[float], b_out: float, y1: float
) -> list[float]:
    """The recursion for na = 1, unrolled (the most common order)."""
    out = [0.0] * len(rows)
    tanh = math.tanh
    units = range(len(w))
    for t, c in enumerate(rows):
        s = b_out
        for j in units:
            s += w[j] * tanh(c[j] + w1[j] * y1)
        out[t] = y1 = s
    return out


def _second_order(
    rows: list[list[float]],
    w1: list[float],
    w2: list[float],
    w: list[float],
    b_out: float,
    y12: tuple[float, float],
) -> list[float]:
    """The recursion for na = 2, unrolled; ``y12`` = (yhat(-1), yhat(-2))."""
    out = [0.0] * len(rows)
    tanh = math.tanh
    units = range(len(w))
    y1, y2 = y12
    for t, c in enumerate(rows):
        s = b_out
        for j in units:
            s += w[j] * tanh(c[j] + w1[j] * y1 + w2[j] * y2)
        out[t] = s
        y2, y1 = y1, s
    return out


def _any_order(
    rows: list[list[float]], wy: list[list[float]], w: list[float], b_out: float,
    past: list[float],
) -> list[float]:
    """The recursion for any na; ``past`` holds the last na outputs, most recent first."""
    out = [0.0] * len(rows)
    tanh = math.tanh
    units = range(len(w))
    lags = range(len(past))
    for t, c in enumerate(rows):
        s = b_out
        for j in units:
            a = c[j]
            wj = wy[j]
            for k in lags:
                a += wj[k] * past[k]
            s += w[j] * tanh(a)
        out[t] = s
        past.pop()
        past.insert(0, s)
    return out


def _recursion_loop(C: np.ndarray, Wy: np.ndarray, w_out: np.ndarray, b_out: float,
                    past: np.ndarray, out: np.ndarray, hidden: np.ndarray) -> None:
    """:func:`simulate_recursion` in the subset numba compiles; writes ``out`` (M,).

    ``hidden`` (M x H) receives the hidden units' outputs, which the Jacobian at the
    same point reuses (:func:`_sensitivity_loop`) instead of evaluating the tanh again.

    ``past`` (na,) holds the last na outputs, most recent first, and is overwritten. The
    sums run in :func:`simulate_recursion`'s order: ``C[t, j] + Wy[j, 0] y1 + Wy[j, 1]
    y2 ...`` inside the tanh, ``b_out + w_out[0] h_0 + ...`` outside.
    """
    M, H = C.shape
    na = Wy.shape[1]
    for t in range(M):
        s = b_out
        for j in range(H):
            a = C[t, j]
            for k in range(na):
                a += Wy[j, k] * past[k]
            h = math.tanh(a)
            hidden[t, j] = h
            s += w_out[j] * h
        out[t] = s
        for k in range(na - 1, 0, -1):
            past[k] = past[k - 1]
        if na > 0:
            past[0] = s


def _sensitivity_loop(Xu: np.ndarray, y_full: np.ndarray, hidden: np.ndarray,
                      W1: np.ndarray, w2: np.ndarray, psi: np.ndarray) -> None:
    """The OE Jacobian into ``psi[na:]`` (row na + t = d yhat(t) / d theta), one pass over t.

    ``y_full`` holds the na outputs before the first row (oldest first) then the M
    simulated ones; ``psi`` has na rows of zeros on top (psi = 0 for the fixed initial
    outputs). Per sample: the regressor phi(t) = [yhat(t-1) .. yhat(t-na), Xu[t]], the
    hidden units h = tanh(W1 [phi; 1]) (given: ``hidden``, from the simulation that
    gave ``y_full``), dF/dtheta (dF/dW1[j, k] = w2[j] (1 - h_j^2) phi_k
    with phi_n = 1, dF/dw2[j] = h_j, dF/dw2[H] = 1: the layout of :func:`.mlp.unpack`),
    dF/dyhat(t-k) = sum_j w2[j] (1 - h_j^2) W1[j, k-1], and the forward sensitivity
    equation psi(t) = dF/dtheta(t) + sum_k dF/dyhat(t-k) psi(t-k). The quantities of
    :meth:`.problems.OutputErrorProblem.jacobian` (numpy and LAPACK's banded solver);
    the sums run in another order, so they agree to round-off.
    """
    M, H, n = Xu.shape[0], W1.shape[0], W1.shape[1] - 1
    na = y_full.shape[0] - M
    p = psi.shape[1]
    split = H * (n + 1)
    phi = np.empty(n)
    delta = np.empty(H)
    for t in range(M):
        for k in range(n):
            phi[k] = y_full[t + na - 1 - k] if k < na else Xu[t, k - na]
        row = psi[t + na]
        for j in range(H):
            h = hidden[t, j]
            delta[j] = w2[j] * (1.0 - h * h)
            for k in range(n):
                row[j * (n + 1) + k] = delta[j] * phi[k]
            row[j * (n + 1) + n] = delta[j]
            row[split + j] = h
        row[p - 1] = 1.0
        for k in range(na):
            g = 0.0
            for j in range(H):
                g += delta[j] * W1[j, k]
            before = psi[t + na - 1 - k]
            for i in range(p):
                row[i] += g * before[i]


@functools.cache
def _compiled(name: str) -> Callable[..., Any] | None:
    """Loop ``name`` of this module compiled by numba (cached on disk).

    None without numba or with ``DIESEL_ROS_JIT=0``.
    """
    if os.environ.get("DIESEL_ROS_JIT", "1") == "0":
        return None
    try:
        import numba
    except ImportError:  # pragma: no cover - numba is a requirement; keep working without
        return None
    loop: Callable[..., Any] = numba.njit(cache=True, nogil=True)(globals()[name])
    return loop


def compiled_sensitivities() -> Callable[..., np.ndarray] | None:
    """The OE Jacobian of :func:`_sensitivity_loop`, compiled; None where nothing compiles.

    The function returned takes ``(Xu, y_init, yhat, hidden, W1, w2)`` (``y_init``
    oldest first, as :class:`.problems.OutputErrorProblem` keeps it; ``hidden`` the
    hidden units along ``yhat``, which :func:`compiled_recursion` writes) and returns psi
    (M x p, C order).
    """
    loop = _compiled("_sensitivity_loop")
    if loop is None:
        return None

    def run(Xu: np.ndarray, y_init: np.ndarray, yhat: np.ndarray, hidden: np.ndarray,
            W1: np.ndarray, w2: np.ndarray) -> np.ndarray:
        na = len(y_init)
        psi = np.zeros((Xu.shape[0] + na, W1.size + w2.size))
        y_full = np.concatenate([np.asarray(y_init, dtype=float), np.asarray(yhat, dtype=float)])
        loop(np.ascontiguousarray(Xu, dtype=float), y_full, hidden,
             np.ascontiguousarray(W1, dtype=float), np.ascontiguousarray(w2, dtype=float), psi)
        return psi[na:]

    return run


def compiled_recursion() -> Callable[..., np.ndarray] | None:
    """:func:`simulate_recursion`, compiled; None with ``DIESEL_ROS_JIT=0`` or no numba.

    The first call imports numba and compiles the loop, or loads it from numba's cache.
    """
    loop = _compiled("_recursion_loop")
    if loop is None:
        return None

    def run(C: np.ndarray, Wy: np.ndarray, w_out: np.ndarray, b_out: float,
            y_init: Sequence[float] | np.ndarray, hidden: np.ndarray | None = None,
            ) -> np.ndarray:
        na = Wy.shape[1]
        out = np.empty(C.shape[0])
        past = np.array([float(v) for v in y_init[:na]], dtype=float)
        hidden = np.empty(C.shape) if hidden is None else hidden
        loop(np.ascontiguousarray(C, dtype=float), np.ascontiguousarray(Wy, dtype=float),
             np.ascontiguousarray(w_out, dtype=float), float(b_out), past, out, hidden)
        return out

    return run
