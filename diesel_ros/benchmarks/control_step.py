"""Cost of one controller sample against the bare arithmetic of eq. (21).

The controller's per-sample work is: input checks, history, the d-1 step opacity
prediction with its sensitivity and dR/dT from a direct model of the paper's structure
(6), the forward pass and dU/dW of NN_U, and eq. (21). The reference is the bare numpy
arithmetic of eq. (21) for the same number of weights, written the plain way (two
rank-one updates with ``np.outer``, one weight step), timed in the same run, interleaved
sample by sample so that both see the same machine load. Figures are noisy on a shared
machine: compare the ratio, not the absolute numbers, across machines.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from diesel_ros.control.controller import ControllerConfig, NeuralController, ReferenceWindow
from diesel_ros.control.direct_model import NeuralDirectModel
from diesel_ros.control.network import NetworkConfig
from diesel_ros.control.surrogate import paper_structure_model


def _bare_eq21(w: np.ndarray, P: np.ndarray, e_y: float, psi_y: np.ndarray, e_z: float,
               psi_z: np.ndarray, eta_z: float) -> tuple[np.ndarray, np.ndarray]:
    Pp = P @ psi_y
    M = P - np.outer(Pp, Pp) / (1.0 + psi_y @ Pp)
    Mp = M @ psi_z
    P = M - np.outer(Mp, Mp) / (1.0 + psi_z @ Mp)
    return w - P @ (e_y * psi_y + eta_z * e_z * psi_z), P


def bench_control_step(
    n_samples: int = 3000, hidden: int = 10, seed: int = 0, model: Any = None,
    warmup: int = 200,
) -> dict[str, float]:
    """Time ``n_samples`` controller samples and as many bare eq. (21) updates.

    ``model``: a ``DieselEngineModel``-like direct model (default: random nets in the
    paper's structure, 5 hidden units each). Returns microseconds (median and p99) for
    both, their ratio, and the weight count.
    """
    direct = NeuralDirectModel(model if model is not None else paper_structure_model(seed=seed))
    ctrl = NeuralController(direct, ControllerConfig(network=NetworkConfig(hidden=hidden),
                                                     eta_op=0.5))
    n = ctrl.net.n_weights
    rng = np.random.default_rng(seed)
    meas = np.column_stack([1500 + 50 * rng.normal(size=n_samples + warmup),
                            0.2 + 0.01 * rng.normal(size=n_samples + warmup),
                            2 + rng.random(n_samples + warmup)])
    refs = ReferenceWindow(1550.0, 1560.0, 1.0, 1.0)
    psi = rng.normal(size=(64, n)) * 0.1
    w_bare, P_bare = np.zeros(n), 10.0 * np.eye(n)
    t_ctrl, t_bare = np.empty(n_samples), np.empty(n_samples)
    clock = time.perf_counter
    for i in range(n_samples + warmup):
        s, a, o = meas[i]
        t0 = clock()
        ctrl.step(float(s), float(a), float(o), refs)
        t1 = clock()
        w_bare, P_bare = _bare_eq21(w_bare, P_bare, 0.1, psi[i % 64], -0.05, psi[(i + 1) % 64],
                                    0.5)
        t2 = clock()
        if i >= warmup:
            t_ctrl[i - warmup], t_bare[i - warmup] = t1 - t0, t2 - t1
        if i % 500 == 499:  # keep the bare P well scaled (it only shrinks)
            P_bare = 10.0 * np.eye(n)
    us_c, us_b = t_ctrl * 1e6, t_bare * 1e6
    return {
        "n_weights": float(n),
        "controller_us_median": float(np.median(us_c)),
        "controller_us_p99": float(np.percentile(us_c, 99)),
        "bare_eq21_us_median": float(np.median(us_b)),
        "bare_eq21_us_p99": float(np.percentile(us_b, 99)),
        "ratio_median": float(np.median(us_c) / np.median(us_b)),
    }
