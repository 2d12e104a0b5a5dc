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

import numpy as np


def simulate_recursion(
    C: np.ndarray, Wy: np.ndarray, w_out: np.ndarray, b_out: float, y_init: list[float]
) -> np.ndarray:
    """Run ``yhat(t) = w_out . tanh(C[t] + Wy [yhat(t-1) .. yhat(t-na)]) + b_out``.

    Args:
        C: (M x H) precomputed input part of the hidden pre-activations.
        Wy: (H x na) weights of the past outputs.
        w_out: (H,) output weights.
        b_out: the output bias.
        y_init: the na outputs before the first row, most recent first.
    """
    na = Wy.shape[1]
    rows = C.tolist()
    out = [0.0] * len(rows)
    tanh = math.tanh
    w = w_out.tolist()
    units = range(len(w))
    if na == 1:
        w1 = Wy[:, 0].tolist()
        y1 = float(y_init[0])
        for t, c in enumerate(rows):
            s = b_out
            for j in units:
                s += w[j] * tanh(c[j] + w1[j] * y1)
            out[t] = y1 = s
    elif na == 2:
        w1 = Wy[:, 0].tolist()
        w2 = Wy[:, 1].tolist()
        y1, y2 = float(y_init[0]), float(y_init[1])
        for t, c in enumerate(rows):
            s = b_out
            for j in units:
                s += w[j] * tanh(c[j] + w1[j] * y1 + w2[j] * y2)
            out[t] = s
            y2, y1 = y1, s
    else:
        wy = Wy.tolist()
        past = [float(v) for v in y_init[:na]]
        lags = range(na)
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
    return np.asarray(out)
