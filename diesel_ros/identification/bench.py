"""Benchmark of the output-error Levenberg-Marquardt fit, for ``make bench``.

The problem is the one docs/BENCHMARKS.md times NNSYSID's ``nnoe`` on (GNU Octave: 10.8 s): the
second-order system of Narendra and Parthasarathy (1990),

    y(t) = y(t-1) y(t-2) (y(t-1) + 2.5) / (1 + y(t-1)^2 + y(t-2)^2) + u(t-1),

N = 1000 samples, u uniform in [-2, 2] (our choice: their training input), a network of
5 tanh units with NN = [na nb nk] = [2 2 1], 100 LM iterations, one start. Beside our
``marquardt`` it runs MINPACK's LM (``scipy.optimize.least_squares(method="lm")``) on the
same residual and the same Jacobian (our sensitivities) from the same NARX start, with
the same budget of 100 criterion evaluations, so the two are compared in one run.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np


def narendra_system(u: np.ndarray) -> np.ndarray:
    """Simulate the Narendra-Parthasarathy second-order system from rest."""
    y = np.zeros(len(u))
    for t in range(2, len(u)):
        y1, y2 = y[t - 1], y[t - 2]
        y[t] = y1 * y2 * (y1 + 2.5) / (1.0 + y1 * y1 + y2 * y2) + u[t - 1]
    return y


def narendra_data(
    n_samples: int = 1000, seed: int = 0, noise: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """``(u (N x 1), y (N,))`` with u uniform in [-2, 2] and optional white output noise."""
    rng = np.random.default_rng(seed)
    u = rng.uniform(-2.0, 2.0, size=n_samples)
    y = narendra_system(u) + noise * rng.normal(size=n_samples)
    return u[:, None], y


def bench_nnoe(
    n_samples: int = 1000, hidden: int = 5, max_iter: int = 100, seed: int = 0
) -> dict[str, Any]:
    """Seconds and final simulation MSE of one NNOE fit, ours against MINPACK's LM.

    Returns a dict with ``ours`` (whole ``NNOE.fit``: NARX start + OE LM), ``ours_lm``
    (the OE LM alone), ``ours_lm_sequential`` (the same with the per-sample recursion
    instead of the Newton trajectory solve) and ``scipy_minpack_lm``; times in seconds.
    """
    from scipy.optimize import least_squares

    from .marquardt import marquardt
    from .nnoe import NNOE

    u, y = narendra_data(n_samples, seed)
    model = NNOE(na=2, nb=[2], nk=[1], hidden=hidden, seed=seed, restarts=1, rel_tol=0.0)
    t0 = time.perf_counter()
    model.fit(u, y, max_iter=max_iter)
    t_fit = time.perf_counter() - t0

    # Same problem, same NARX start, for the LM-only comparisons.
    u_chk, y_chk = model._as_inputs(u), model._as_output(y, len(y))
    oe, narx, scaling = model._problems(u_chk, y_chk)
    var = float(scaling["y_std"]) ** 2
    from . import mlp

    theta0 = mlp.init_params(np.random.default_rng([seed, 0]), model.n_regressors, hidden)
    t0 = time.perf_counter()
    theta0 = marquardt(narx, theta0, max_iter=model.narx_iter).theta
    t_narx = time.perf_counter() - t0
    M = oe.target.size

    results: dict[str, Any] = {}
    for name, newton in (("ours_lm", True), ("ours_lm_sequential", False)):
        oe.newton = newton
        oe.forget_reference()
        t0 = time.perf_counter()
        r = marquardt(oe, theta0, max_iter=max_iter, rel_tol=0.0)
        results[name] = {
            "seconds": time.perf_counter() - t0,
            "mse": r.sse / M * var,
            "evaluations": r.n_iter,
            "accepted": r.n_accepted,
        }
    oe.newton = True
    oe.forget_reference()
    memo: dict[str, Any] = {}

    def fun(theta: np.ndarray) -> np.ndarray:
        e, cache = oe.residuals(theta)
        memo.update(theta=theta.copy(), cache=cache)
        return e

    def jac(theta: np.ndarray) -> np.ndarray:
        if not np.array_equal(memo.get("theta"), theta):
            fun(theta)
        return -oe.jacobian(theta, memo["cache"])  # d e / d theta

    t0 = time.perf_counter()
    s = least_squares(fun, theta0, jac=jac, method="lm", max_nfev=max_iter)
    results["scipy_minpack_lm"] = {
        "seconds": time.perf_counter() - t0,
        "mse": float(np.mean(s.fun**2)) * var,
        "evaluations": int(s.nfev),
        "jacobians": int(s.njev),
    }
    return {
        "problem": f"Narendra 2nd order, N={n_samples}, hidden={hidden}, NN=[2 2 1], "
        f"{max_iter} LM iterations, 1 start",
        "ours": {"seconds": t_fit, "mse": model.mse_, "narx_start_seconds": t_narx},
        **results,
        "nnsysid_octave_seconds_measured": 10.8,
    }


if __name__ == "__main__":
    import json

    # The NNSYSID comparison case, then one of the engine sub-models' size.
    print(
        json.dumps(
            {
                "nnsysid_case": bench_nnoe(),
                "engine_size_case": bench_nnoe(n_samples=15000, hidden=10),
            },
            indent=2,
        )
    )
