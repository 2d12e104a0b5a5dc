"""Goodness-of-fit figures shared by every fit (the Diesel pipeline and the generic fit)."""

from __future__ import annotations

import numpy as np


def fit_percent(measured: np.ndarray, simulated: np.ndarray) -> float:
    """FIT = 100 (1 - ||y - y_sim|| / ||y - mean(y)||), in %.

    NaN when the measured signal is constant: no model can be judged against a signal
    that has nothing to explain, and 0 or 100 % would both mislead.
    """
    y = np.asarray(measured, dtype=float)
    ys = np.asarray(simulated, dtype=float)
    denom = float(np.linalg.norm(y - y.mean()))
    if denom == 0.0:
        return float("nan")
    return float(100.0 * (1.0 - np.linalg.norm(y - ys) / denom))
