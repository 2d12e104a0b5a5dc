"""Benchmark of the output-error Levenberg-Marquardt fit, for ``make bench``.

The problem is NNSYSID's own test case for ``nnoe``: the second-order system of Narendra
and Parthasarathy (1990),

    y(t) = y(t-1) y(t-2) (y(t-1) + 2.5) / (1 + y(t-1)^2 + y(t-2)^2) + u(t-1),

N = 1000 samples, u uniform in [-2, 2] (our choice: their training input), a network of
5 tanh units with NN = [na nb nk] = [2 2 1], 100 LM iterations, one start. Beside our
``marquardt`` it runs MINPACK's LM (``scipy.optimize.least_squares(method="lm")``) on the
same residual and the same Jacobian (our sensitivities) from the same NARX start, with
the same budget of 100 criterion evaluations, so the two are compared in one run.
:func:`bench_nnoe_vs_nnsysid` runs NNSYSID 2.0's ``nnoe`` itself in GNU Octave on the same
data beside the plain ``NNOE.fit``, where Octave and the toolbox are installed
(``NNSYSID_DIR``), and says why it skipped otherwise.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from typing import Any

import numpy as np

from diesel_ros.nnsysid.problems import OutputErrorProblem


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

    Args:
        n_samples: length of the Narendra record.
        hidden: tanh units of the network.
        max_iter: LM iterations (criterion evaluations) of every run.
        seed: data and initial weights.

    Returns:
        A dict with ``ours`` (whole ``NNOE.fit``: NARX start + OE LM), ``ours_lm`` (the
        OE LM alone), ``ours_lm_newton_numpy`` and ``ours_lm_sequential`` (the same LM
        through the numpy routes, :func:`_our_lm_runs`) and ``scipy_minpack_lm``; times
        in seconds.
    """
    from diesel_ros.nnsysid import mlp
    from diesel_ros.nnsysid.marquardt import marquardt
    from diesel_ros.nnsysid.nnoe import NNOE
    from diesel_ros.nnsysid.problems import compile_kernels

    u, y = narendra_data(n_samples, seed)
    model = NNOE(na=2, nb=[2], nk=[1], hidden=hidden, seed=seed, restarts=1, rel_tol=0.0)
    compile_kernels()  # numba's first call (cache load or compile) is not the fit's speed
    t0 = time.perf_counter()
    model.fit(u, y, max_iter=max_iter)
    t_fit = time.perf_counter() - t0

    # Same problem, same NARX start, for the LM-only comparisons.
    oe, narx, scaling = model.training_problems(model.check_segments([(u, y)]))
    assert isinstance(oe, OutputErrorProblem)  # one record: not a stack of several
    var = float(scaling["y_std"]) ** 2
    theta0 = mlp.init_params(np.random.default_rng([seed, 0]), model.n_regressors, hidden)
    t0 = time.perf_counter()
    theta0 = marquardt(narx, theta0, max_iter=model.narx_iter).theta
    t_narx = time.perf_counter() - t0
    results = _our_lm_runs(oe, theta0, max_iter, var)
    results["scipy_minpack_lm"] = _minpack_run(oe, theta0, max_iter, var)
    return {
        "problem": f"Narendra 2nd order, N={n_samples}, hidden={hidden}, NN=[2 2 1], "
        f"{max_iter} LM iterations, 1 start",
        "ours": {"seconds": t_fit, "mse": model.mse_, "narx_start_seconds": t_narx},
        **results,
    }


def _our_lm_runs(
    oe: OutputErrorProblem, theta0: np.ndarray, max_iter: int, var: float
) -> dict[str, Any]:
    """Our OE LM from ``theta0``: as a fit runs it, and the two numpy routes it replaced.

    ``ours_lm``: the compiled recursion and Jacobian (numba; what ``NNOE.fit`` runs);
    ``ours_lm_newton_numpy``: the Newton trajectory solve and LAPACK's banded solver for
    the Jacobian (what a fit runs with ``DIESEL_ROS_JIT=0``, and ran before the compiled
    loops); ``ours_lm_sequential``: the same with the recursion in Python instead of
    Newton's method.
    """
    from diesel_ros.nnsysid.marquardt import marquardt

    M = oe.target.size
    results: dict[str, Any] = {}
    routes = (("ours_lm", True, True), ("ours_lm_newton_numpy", False, True),
              ("ours_lm_sequential", False, False))
    for name, compiled, newton in routes:
        run = oe.fork()
        run.compiled, run.newton = compiled, newton
        t0 = time.perf_counter()
        r = marquardt(run, theta0, max_iter=max_iter, rel_tol=0.0)
        results[name] = {
            "seconds": time.perf_counter() - t0,
            "mse": r.sse / M * var,
            "evaluations": r.n_iter,
            "accepted": r.n_accepted,
        }
    return results


def _minpack_run(
    oe: OutputErrorProblem, theta0: np.ndarray, max_iter: int, var: float
) -> dict[str, Any]:
    """MINPACK's LM on the same residual and Jacobian, with the same evaluation budget."""
    from scipy.optimize import least_squares

    memo: dict[str, Any] = {}

    def fun(theta: np.ndarray) -> np.ndarray:
        e, cache = oe.residuals(theta)
        memo.update(theta=theta.copy(), cache=cache)
        return e

    def jac(theta: np.ndarray) -> np.ndarray:
        if "theta" not in memo or not np.array_equal(memo["theta"], theta):
            fun(theta)
        return -oe.jacobian(theta, memo["cache"])  # d e / d theta

    from diesel_ros.nnsysid import one_blas_thread

    t0 = time.perf_counter()
    with one_blas_thread():  # the thread count our LM runs on, so the two compare
        s = least_squares(fun, theta0, jac=jac, method="lm", max_nfev=max_iter)
    return {
        "seconds": time.perf_counter() - t0,
        "mse": float(np.mean(s.fun**2)) * var,
        "evaluations": int(s.nfev),
        "jacobians": int(s.njev),
    }


def plain_fit_seconds(repeats: int = 3) -> dict[str, Any]:
    """Best of ``repeats`` of the plain API on the NNSYSID case, in this process.

    ``first_seconds`` is the first of them, which in a fresh process also loads numba
    and the compiled loops from its cache (the imports of ``diesel_ros.nnsysid``
    themselves are not counted).

    ``NNOE(na=2, nb=[2], nk=[1], hidden=5, seed=0).fit(u, y, max_iter=100)``: the call a
    user writes, with nothing around it (the library picks its BLAS threads itself).
    """
    from threadpoolctl import threadpool_info

    from diesel_ros.nnsysid import NNOE

    u, y = narendra_data(1000, 0)
    times, mse = [], 0.0
    for _ in range(repeats):
        t0 = time.perf_counter()
        model = NNOE(na=2, nb=[2], nk=[1], hidden=5, seed=0).fit(u, y, max_iter=100)
        times.append(time.perf_counter() - t0)
        mse = model.mse_
    blas = [int(i["num_threads"]) for i in threadpool_info() if i.get("user_api") == "blas"]
    return {"seconds": min(times), "first_seconds": times[0], "mse": mse,
            "caller_blas_threads": max(blas, default=0)}


def bench_nnoe_plain_api(repeats: int = 3) -> dict[str, Any]:
    """The plain API in this process against the same fit under ``OPENBLAS_NUM_THREADS=1``.

    The reference runs in a subprocess whose environment pins OpenBLAS to one thread
    before numpy loads, the fastest a caller could make it; the ratio says how close the
    library's own choice of threads comes (issue 19's bar: within 1.2x under load).
    """
    plain = plain_fit_seconds(repeats)
    code = ("import json; from diesel_ros.benchmarks.nnoe import plain_fit_seconds; "
            f"print(json.dumps(plain_fit_seconds({int(repeats)})))")
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                          text=True, check=True, timeout=600)
    pinned = json.loads(done.stdout.strip().splitlines()[-1])
    return {
        "problem": "Narendra 2nd order, N=1000, NNOE(na=2, nb=[2], nk=[1], hidden=5, seed=0)"
        ".fit(u, y, max_iter=100), 3 restarts (the default, not screened)",
        "plain_api_seconds": plain["seconds"],
        "plain_api_caller_blas_threads": plain["caller_blas_threads"],
        "openblas_num_threads_1_seconds": pinned["seconds"],
        "first_fit_in_fresh_process_seconds": pinned["first_seconds"],
        "plain_over_one_thread": plain["seconds"] / pinned["seconds"],
        "same_mse": plain["mse"] == pinned["mse"],
        "mse": plain["mse"],
        "repeats": repeats,
        "load_average_1min": os.getloadavg()[0],
    }


#: the environment variable naming the directory of NNSYSID 2.0's m-files (nnoe.m, marq.m..)
NNSYSID_ENV = "NNSYSID_DIR"

#: Octave's side: NNSYSID's nnoe on the data in u.txt / y.txt of its working directory,
#: NARX start included (nnoe's own, W1 = W2 = []), the stopping tests off so that it runs
#: its ``maxiter`` accepted iterations as our LM runs its budget; one line to parse.
_OCTAVE_SCRIPT = """\
addpath('{root}');
U = load('u.txt')'; Y = load('y.txt')';
rand('state', {seed});
NetDef = ['{hidden_row}'; 'L{dashes}'];
tr = settrain; tr.maxiter = {max_iter}; tr.critterm = 0; tr.gradterm = 0; tr.paramterm = 0;
t0 = tic; c0 = cputime;
[W1, W2, crit, it] = nnoe(NetDef, [2 2 1], [], [], tr, Y, U);
c = cputime - c0; s = toc(t0);
printf('\\nNNOE_RESULT %.6f %.6f %d %.12g\\n', s, c, it, crit(end));
"""


def octave_nnoe(u: np.ndarray, y: np.ndarray, hidden: int = 5, max_iter: int = 100,
                seed: int = 0, timeout: float = 1800.0) -> dict[str, Any]:
    """NNSYSID 2.0's ``nnoe`` in GNU Octave on ``(u, y)``: seconds inside Octave, MSE.

    Runs where ``octave`` is on PATH and ``NNSYSID_DIR`` names a directory holding the
    toolbox's ``nnoe.m``; otherwise returns ``{"skipped": why}``, so that CI and a
    ``make bench`` without Octave still run. The toolbox is not part of this project
    (nothing here fetches or builds it): point the variable at a copy of it.

    The times are ``tic``/``toc`` (wall) and ``cputime`` (CPU) around the ``nnoe`` call
    (Octave's start and the data's load excluded). NNSYSID's criterion is SSE / (2 N), so
    the simulation MSE is twice its last value; its ``iteration`` counts accepted steps.
    """
    import shutil
    import tempfile
    from pathlib import Path

    octave = shutil.which("octave")
    root = os.environ.get(NNSYSID_ENV, "")
    if octave is None:
        return {"skipped": "octave is not on PATH"}
    if not root:
        return {"skipped": f"{NNSYSID_ENV} is not set (the directory of NNSYSID 2.0's nnoe.m)"}
    if not (Path(root) / "nnoe.m").is_file():
        return {"skipped": f"no nnoe.m in {NNSYSID_ENV}={root}"}
    if "'" in root:
        return {"skipped": f"{NNSYSID_ENV} holds a quote, which the Octave script cannot take"}
    with tempfile.TemporaryDirectory() as tmp:
        np.savetxt(Path(tmp) / "u.txt", np.asarray(u, dtype=float).reshape(len(y), -1))
        np.savetxt(Path(tmp) / "y.txt", np.asarray(y, dtype=float).reshape(-1, 1))
        script = Path(tmp) / "run_nnoe.m"
        script.write_text(_OCTAVE_SCRIPT.format(
            root=str(Path(root).resolve()), seed=int(seed), hidden_row="H" * int(hidden),
            dashes="-" * (int(hidden) - 1), max_iter=int(max_iter)))
        try:
            done = subprocess.run([octave, "--no-gui", "--no-window-system", "--norc", "-q",
                                   str(script)], cwd=tmp, capture_output=True, text=True,
                                  timeout=timeout)
        except subprocess.TimeoutExpired:
            return {"skipped": f"octave's nnoe ran past {timeout:g} s"}
    line = next((ln for ln in done.stdout.splitlines() if ln.startswith("NNOE_RESULT ")), None)
    if line is None:
        tail = (done.stderr or done.stdout).strip().splitlines()[-3:]
        return {"skipped": f"octave exited {done.returncode} without a result: {tail}"}
    seconds, cpu, iterations, crit = line.split()[1:]
    return {"seconds": float(seconds), "cpu_seconds": float(cpu),
            "accepted_iterations": int(iterations),
            "mse": 2.0 * float(crit), "octave": octave, "toolbox": str(Path(root).resolve())}


def bench_nnoe_vs_nnsysid(max_iter: int = 100) -> dict[str, Any]:
    """The plain ``NNOE.fit`` against NNSYSID's ``nnoe`` in Octave, in one run (issue 19).

    NNSYSID's Narendra case (N = 1000, 5 tanh units, NN = [2 2 1]), the same data both
    sides. Ours twice around Octave's run, so the two meet the same load (the slower of
    the two is the figure): the plain API as a user writes it (``NNOE(na=2, nb=[2],
    nk=[1], hidden=5, seed=0).fit(u, y, max_iter=100)``: 3 restarts, each with a 50-step
    NARX start and 100 OE steps, three times nnoe's work; ``screened_*`` is the same
    with ``screen_iter=30``) and the like-for-like fit (one start, a
    100-step NARX start as nnoe's, no early stop). Wall and CPU time both: on a shared
    machine the wall times also count the neighbours, the CPU times each side's own work.
    Without Octave or the toolbox the Octave side says why it was skipped and no ratio is
    given.
    """
    from diesel_ros.nnsysid import NNOE

    u, y = narendra_data(1000, 0)

    def ours() -> dict[str, float]:
        t0, c0 = time.perf_counter(), time.process_time()
        plain = NNOE(na=2, nb=[2], nk=[1], hidden=5, seed=0).fit(u, y, max_iter=max_iter)
        t1, c1 = time.perf_counter(), time.process_time()
        like = NNOE(na=2, nb=[2], nk=[1], hidden=5, seed=0, restarts=1, narx_iter=100,
                    rel_tol=0.0).fit(u, y, max_iter=max_iter)
        t2, c2 = time.perf_counter(), time.process_time()
        screened = NNOE(na=2, nb=[2], nk=[1], hidden=5, seed=0,
                        screen_iter=30).fit(u, y, max_iter=max_iter)
        t3 = time.perf_counter()
        return {"plain": t1 - t0, "one_start": t2 - t1, "plain_cpu": c1 - c0,
                "one_start_cpu": c2 - c1, "plain_mse": float(plain.mse_),
                "one_start_mse": float(like.mse_), "screened": t3 - t2,
                "screened_mse": float(screened.mse_)}

    # one small fit first: the imports and first-call set-up are not the fit's speed
    NNOE(na=2, nb=[2], nk=[1], hidden=5, seed=0, restarts=1).fit(u[:200], y[:200], max_iter=2)
    load = [os.getloadavg()[0]]
    before = ours()
    load.append(os.getloadavg()[0])
    octave = octave_nnoe(u, y, hidden=5, max_iter=max_iter)
    load.append(os.getloadavg()[0])
    after = ours() if "seconds" in octave else before
    load.append(os.getloadavg()[0])
    out: dict[str, Any] = {
        "problem": f"Narendra 2nd order, N=1000, 5 tanh units, NN=[2 2 1], {max_iter} LM "
                   "iterations",
        "plain_api_seconds": max(before["plain"], after["plain"]),
        "plain_api_cpu_seconds": max(before["plain_cpu"], after["plain_cpu"]),
        "plain_api_mse": before["plain_mse"],
        "one_start_seconds": max(before["one_start"], after["one_start"]),
        "one_start_cpu_seconds": max(before["one_start_cpu"], after["one_start_cpu"]),
        "one_start_mse": before["one_start_mse"],
        "screened_seconds": max(before["screened"], after["screened"]),
        "screened_mse": before["screened_mse"],
        "nnsysid_octave": octave,
        "load_average_1min": load,
    }
    if "seconds" in octave:
        out["octave_over_plain_api"] = octave["seconds"] / out["plain_api_seconds"]
        out["octave_over_one_start"] = octave["seconds"] / out["one_start_seconds"]
        out["octave_over_screened"] = octave["seconds"] / out["screened_seconds"]
        out["octave_over_plain_api_cpu"] = octave["cpu_seconds"] / out["plain_api_cpu_seconds"]
        out["octave_over_one_start_cpu"] = (octave["cpu_seconds"]
                                            / out["one_start_cpu_seconds"])
    return out


def bench_fit_kinds(bag_dir: str | None = None, deep_steps: int | None = None) -> dict[str, Any]:
    """``fit --kind nnoe`` and ``--kind deep`` on the shipped bags: seconds and FIT.

    Speed from the pump position (15 001 samples of ``bags/identification``), each model
    then simulated freely on ``bags/validation``; the FIT (%) is the one ``simulate``
    writes. ``deep_steps`` shortens the deep training (default: its own limits).
    """
    from dataclasses import replace
    from pathlib import Path

    from diesel_ros.fitting.dataset import load_experiment
    from diesel_ros.fitting.deep import DeepSettings
    from diesel_ros.fitting.generic import fit_model, metrics

    root = Path(bag_dir) if bag_dir else Path(__file__).resolve().parents[2] / "bags"
    cols = (["/engine/pump_position"], "/engine/speed")
    train = load_experiment(root / "identification", *cols)
    val = load_experiment(root / "validation", *cols)
    settings = DeepSettings() if deep_steps is None else replace(DeepSettings(),
                                                                 max_steps=deep_steps)
    out: dict[str, Any] = {"samples": train.n_samples}
    for kind in ("nnoe", "deep"):
        t0 = time.perf_counter()
        model = fit_model([train], cols[0], cols[1], kind, deep_settings=settings)
        seconds = time.perf_counter() - t0
        assert val.y is not None
        fit = metrics(val.y, model.simulate(val.u, val.y), model.max_lag)
        out[kind] = {"seconds": seconds, "validation_fit": fit["fit"],
                     "validation_rmse": fit["rmse"], "heldout_rmse": model.heldout_rmse}
    return out


def wiener_hammerstein_data(
    n_samples: int, seed: int, noise: float = 0.005
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(u (N x 1), noisy y, clean y)`` of a six-state Wiener-Hammerstein system.

    A 3rd-order Chebyshev low-pass (cut-off 0.25 of Nyquist), ``tanh(2 x)``, a second
    3rd-order Chebyshev (0.35), driven by white Gaussian noise: a state that three past
    outputs do not describe, where a low-order NNOE is not enough.
    """
    from scipy.signal import cheby1, lfilter

    b1, a1 = cheby1(3, 0.5, 0.25)
    b2, a2 = cheby1(3, 0.5, 0.35)
    rng = np.random.default_rng(seed)
    u = rng.normal(size=n_samples)
    y = np.asarray(lfilter(b2, a2, np.tanh(2.0 * np.asarray(lfilter(b1, a1, u)))))
    return u[:, None], y + noise * rng.normal(size=n_samples), y


def bench_high_order(max_seconds: float = 150.0) -> dict[str, Any]:
    """NNOE against deep where the deep model should win: the Wiener-Hammerstein system.

    6000 samples to fit (held-out selection as ``diesel-ros fit``), 3000 fresh noise-free
    samples to test the free run on; seconds, test FIT (%) and held-out RMSE per kind.
    """
    from diesel_ros.fitting.dataset import Experiment
    from diesel_ros.fitting.deep import DeepSettings
    from diesel_ros.fitting.generic import fit_model, metrics

    u, y, _ = wiener_hammerstein_data(6000, 1)
    u_t, _, y_t = wiener_hammerstein_data(3000, 2)
    out: dict[str, Any] = {}
    for kind in ("nnoe", "deep"):
        t0 = time.perf_counter()
        model = fit_model([Experiment("wiener-hammerstein", u, y)], ["u"], "y", kind,
                          deep_settings=DeepSettings(max_seconds=max_seconds))
        seconds = time.perf_counter() - t0
        test = metrics(y_t, model.simulate(u_t, y_t), model.max_lag)
        out[kind] = {"seconds": seconds, "test_fit": test["fit"], "test_rmse": test["rmse"],
                     "heldout_rmse": model.heldout_rmse}
    return out


if __name__ == "__main__":
    import json

    # The NNSYSID comparison case, then one of the engine sub-models' size.
    print(
        json.dumps(
            {
                "nnsysid_case": bench_nnoe(),
                "engine_size_case": bench_nnoe(n_samples=15000, hidden=10),
                "nnsysid_case_plain_api": bench_nnoe_plain_api(),
                "nnsysid_case_vs_octave": bench_nnoe_vs_nnsysid(),
                "fit_kinds_shipped_bags": bench_fit_kinds(),
                "fit_kinds_wiener_hammerstein": bench_high_order(),
            },
            indent=2,
        )
    )
