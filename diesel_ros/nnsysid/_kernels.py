"""The sequential inner loops of output-error simulation, kept as small as possible.

Simulating an OE model is inherently sequential (each output feeds the next regressor),
so this is the only code that runs once per sample. All terms that do not depend on
past outputs are computed beforehand, vectorised, into ``C[t, j]`` (input part plus bias
of hidden unit j), and the loop only adds ``sum_k Wy[j, k] yhat(t-k)``, applies tanh and
sums the output layer. Plain Python floats beat per-sample numpy calls for networks this
small (measured: 1.3 us against 2.3 us per sample with 8 units and na = 2; torch 26 us).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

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
