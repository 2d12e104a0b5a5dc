"""Closed-loop figures of merit (INTERFACE.md, ``metrics.json``).

* ``speed_rmse``: RMS of R_ref(k) - R(k) over the whole run, rpm.
* ``speed_rmse_transient``: the same over the acceleration samples only: those where the
  speed reference rises, R_ref(k) > R_ref(k-1), plus a settling window (default 2 s)
  after each of them (:func:`diesel_ros.signals.reference.transient_mask`). That is
  where the paper's trade-off lives: the pollution constraint costs speed there.
* ``opacity_peak``: max Op(k), %.
* ``opacity_excess``: sum of max(0, Op(k) - Op_ref(k)) * Ts, the time integral of the
  opacity above the constraint, % * s.
"""

from __future__ import annotations

import numpy as np

from diesel_ros.signals.reference import transient_mask


def speed_rmse(speed: np.ndarray, speed_ref: np.ndarray) -> float:
    """RMS speed tracking error over the run, rpm."""
    e = np.asarray(speed_ref, dtype=float) - np.asarray(speed, dtype=float)
    return float(np.sqrt(np.mean(e * e)))


def speed_rmse_transient(
    speed: np.ndarray, speed_ref: np.ndarray, sample_time: float, settle: float = 2.0
) -> float:
    """RMS speed error over rising-reference samples plus ``settle`` s after each, rpm."""
    ref = np.asarray(speed_ref, dtype=float)
    mask = transient_mask(ref, round(settle / sample_time))
    if not mask.any():
        return 0.0
    e = ref[mask] - np.asarray(speed, dtype=float)[mask]
    return float(np.sqrt(np.mean(e * e)))


def opacity_peak(opacity: np.ndarray) -> float:
    """Largest opacity of the run, %."""
    return float(np.max(opacity))


def opacity_excess(opacity: np.ndarray, opacity_ref: np.ndarray, sample_time: float) -> float:
    """Integral of max(0, Op - Op_ref) dt, % * s (rectangle rule on the sample grid)."""
    over = np.asarray(opacity, dtype=float) - np.asarray(opacity_ref, dtype=float)
    return float(np.sum(np.maximum(over, 0.0)) * sample_time)


def closed_loop_metrics(run: dict[str, np.ndarray], sample_time: float,
                        settle: float = 2.0) -> dict[str, float]:
    """All four metrics of a :func:`run_closed_loop` result, keys as in metrics.json."""
    speed, ref = run["speed"], run["speed_ref"]
    return {
        "speed_rmse": speed_rmse(speed, ref),
        "speed_rmse_transient": speed_rmse_transient(speed, ref, sample_time, settle),
        "opacity_peak": opacity_peak(run["opacity"]),
        "opacity_excess": opacity_excess(run["opacity"], run["opacity_ref"], sample_time),
    }
