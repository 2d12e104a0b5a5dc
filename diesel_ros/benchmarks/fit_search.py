"""``diesel-ros fit``'s default search against the best hand-picked NNOE, on built systems.

For each system: a noisy record to fit and a fresh noise-free record to test the free run
on. The default search (``fit_model(kind="nnoe")`` with ``diesel-ros fit``'s default
budget) is timed and scored on the test record; beside it, every structure of a grid an
expert would try is trained on the same record with the library's default training
(``NNOE(...).fit``: 3 restarts, 100 LM iterations, the start of lowest *training*
criterion kept). Three references come from that grid:

- ``best`` (``ratio``): the structure of lowest *test* RMSE. It selects on the test
  record, which no expert has: an oracle, the most a hand-pick among these structures
  could reach, and where the structures fit to the noise level but free-run
  differently (Duffing), it is the luckiest of the grid's draws, not a structure choice;
- ``by_fpe`` (``ratio_by_fpe``): the structure of lowest FPE on the training record, the
  pick an expert following NNSYSID makes without the test record;
- ``median_test_rmse`` (``ratio_median``): the grid's median test RMSE, what a structure
  picked from the grid without information typically gets.

The default search's ratio to each is reported; the bar (``ratio`` <= 1.10) is the
oracle's and stays so.

Systems (all simulated here, so no published figures exist for these exact records):

- ``narendra``: the second-order system of Narendra and Parthasarathy (1990), the one
  the search was developed on;
- ``wiener_hammerstein``: Chebyshev filter, tanh, Chebyshev filter (six states);
- ``duffing``: a Silverbox-style forced Duffing oscillator
  ``y'' + 2 zeta w y' + w^2 y + a y^3 = u`` (RK4), driven by low-pass noise;
- ``bouc_wen``: the Bouc-Wen hysteretic oscillator of the Noël-Schoukens benchmark
  (its equations and parameters, our own excitation and records), added after the
  search was finished, as a check it was never run on while it was being changed;
- ``cascaded_tanks``: two tanks in cascade with overflow (the equations of the
  cascaded-tanks benchmark, our parameters and records, its record lengths of 1024
  samples), added after the search was changed on the Duffing record, for the same
  reason;
- ``ph``, ``cstr``, ``dead_zone_backlash``: a pH neutralisation tank (Henson and Seborg
  1994), an exothermic CSTR (Morningred, Paden, Seborg and Mellichamp 1992) and a dead
  zone, resonance and backlash chain (the nonlinearities of Tao and Kokotovic 1996),
  each driven by multi-level random steps, added after every change to the search and
  never used to change it: the measurement of what it does on records it has not seen.

``python -m diesel_ros.benchmarks.fit_search [SYSTEM ...] [--budget=S] [--search-only]
[--prune|--no-prune]`` prints one JSON object per system (``--search-only``: without the
hand-picked grid; ``--prune``: the search with OBS pruning, default: the library's).
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np

from diesel_ros.benchmarks.nnoe import narendra_system, wiener_hammerstein_data

Data = tuple[np.ndarray, np.ndarray, np.ndarray]
SKIP = 12  # test samples every model starts from (the largest lag of any candidate)


def narendra_data(n: int, seed: int, noise: float = 0.05) -> Data:
    """``(u (N x 1), noisy y, clean y)`` of the Narendra system, u uniform in [-2, 2]."""
    rng = np.random.default_rng(seed)
    u = rng.uniform(-2.0, 2.0, n)
    y = narendra_system(u)
    return u[:, None], y + noise * rng.normal(size=n), y


def duffing_data(n: int, seed: int, noise: float = 0.01) -> Data:
    """``(u, noisy y, clean y)`` of a Duffing oscillator sampled every 0.3 time units.

    w = 1, zeta = 0.1, a = 1; the input is white noise through a first-order low-pass
    (pole 0.7), scaled so the displacement reaches about +-1.5, where the cubic
    stiffness more than doubles the linear one.
    """
    from scipy.signal import lfilter

    rng = np.random.default_rng(seed)
    u = 0.9 * np.asarray(lfilter([1.0], [1.0, -0.7], rng.normal(size=n)))
    w, zeta, a, dt, sub = 1.0, 0.1, 1.0, 0.3, 4
    h = dt / sub

    def f(x: np.ndarray, uk: float) -> np.ndarray:
        return np.array([x[1], uk - 2 * zeta * w * x[1] - w**2 * x[0] - a * x[0] ** 3])

    x, y = np.zeros(2), np.empty(n)
    for k in range(n):
        y[k] = x[0]
        x = _rk4(f, x, u[k], h, sub)  # input held over the sample (zero-order hold)
    return u[:, None], y + noise * rng.normal(size=n), y


def bouc_wen_data(n: int, seed: int, noise: float = 0.01) -> Data:
    """``(u, noisy y, clean y)`` of a Bouc-Wen hysteretic oscillator at 750 Hz.

    The structure and parameters of the Bouc-Wen benchmark of Noël and Schoukens (2016):
    ``m y'' + c y' + k y + z = u`` with the hysteretic force
    ``z' = alpha y' - beta (gamma |y'| |z|^(nu-1) z + delta y' |z|^nu)``, m = 2 kg,
    c = 10 N s/m, k = 5e4 N/m, alpha = 5e4 N/m, beta = 1e3 m^-1, gamma = 0.8,
    delta = -1.1, nu = 1; sampled at 750 Hz, RK4 with 20 steps per sample. The input
    here is Gaussian noise low-passed at about 150 Hz (the benchmark's band edge) at
    50 N RMS, the benchmark's level, not its multisine; output noise ``noise`` times
    the output's standard deviation. Three states (y, y', z) and a non-smooth
    nonlinearity: a system this search was not developed on.
    """
    from scipy.signal import butter, lfilter

    rng = np.random.default_rng(seed)
    fs, sub = 750.0, 20
    b, a = butter(4, 150.0 / (fs / 2))
    w = np.asarray(lfilter(b, a, rng.normal(size=n + 200)))[200:]
    u = 50.0 * w / np.std(w)
    m, c, k, alpha, beta, gamma, delta = 2.0, 10.0, 5e4, 5e4, 1e3, 0.8, -1.1
    h = 1.0 / (fs * sub)

    def f(x: np.ndarray, uk: float) -> np.ndarray:
        v, z = x[1], x[2]
        return np.array([v, (uk - c * v - k * x[0] - z) / m,
                         alpha * v - beta * (gamma * abs(v) * z + delta * v * abs(z))])

    x, y = np.zeros(3), np.empty(n)
    for i in range(n):
        y[i] = x[0]
        x = _rk4(f, x, u[i], h, sub)
    return u[:, None], y + noise * float(np.std(y)) * rng.normal(size=n), y


def cascaded_tanks_data(n: int, seed: int, noise: float = 0.01) -> Data:
    """``(u, noisy y, clean y)`` of two cascaded tanks with overflow, sampled every 4 s.

    The equations of the cascaded-tanks benchmark of Schoukens, Mattsson, Wigren and
    Noël (2016), Torricelli's law for each tank:
    ``x1' = -k1 sqrt(x1) + k4 u``, ``x2' = k2 sqrt(x1) - k3 sqrt(x2)``, ``y = x2``, each
    level held in [0, 10] (a tank that is full overflows and the spilt water is lost:
    the benchmark's hard nonlinearity beside the soft square roots). k1 = k2 = 0.05,
    k3 = 0.045, k4 = 0.025 are our values, not the benchmark's identified ones (the
    upper tank fills at a steady 6.3 V, the lower one at 5.7 V; on the fit record the
    lower tank is full 4 % of the time, on the test record never). RK4, 10 steps a
    sample. The input is Gaussian noise low-passed at 0.115 of the Nyquist frequency
    (the benchmark's multisine band), 5 V +- 2 V RMS, clipped to [0, 10] V; 200
    samples of warm-up are dropped, so each record starts mid-motion. Output noise:
    ``noise`` times the output's standard deviation. Added after the search was
    changed for the Duffing record: a system the search was never developed on.
    """
    from scipy.signal import butter, lfilter

    rng = np.random.default_rng(seed)
    warm, sub, dt = 200, 10, 4.0
    b, a = butter(2, 0.115)
    w = np.asarray(lfilter(b, a, rng.normal(size=n + warm + 200)))[200:]
    u = np.clip(5.0 + 2.0 * w / np.std(w), 0.0, 10.0)
    k1, k2, k3, k4, top = 0.05, 0.05, 0.045, 0.025, 10.0
    h = dt / sub

    def f(x: np.ndarray, uk: float) -> np.ndarray:
        r1, r2 = np.sqrt(max(x[0], 0.0)), np.sqrt(max(x[1], 0.0))
        return np.array([-k1 * r1 + k4 * uk, k2 * r1 - k3 * r2])

    x, y = np.array([5.0, 6.0]), np.empty(n + warm)
    for i in range(n + warm):
        y[i] = x[1]
        for _ in range(sub):
            k_1 = f(x, u[i])
            k_2 = f(x + h / 2 * k_1, u[i])
            k_3 = f(x + h / 2 * k_2, u[i])
            k_4 = f(x + h * k_3, u[i])
            x = np.clip(x + h / 6 * (k_1 + 2 * k_2 + 2 * k_3 + k_4), 0.0, top)
    u, y = u[warm:], y[warm:]
    return u[:, None], y + noise * float(np.std(y)) * rng.normal(size=n), y


def _random_steps(rng: np.random.Generator, n: int, lo: float, hi: float, hold: tuple[int, int]
                  ) -> np.ndarray:
    """Multi-level random steps: levels uniform in [lo, hi], each held for ``hold`` samples.

    The hold is a uniform random count in ``hold`` (inclusive), so the record visits the
    whole operating range and settles at some levels, where a static nonlinearity shows.
    """
    u = np.empty(n)
    k = 0
    while k < n:
        m = int(rng.integers(hold[0], hold[1] + 1))
        u[k:k + m] = rng.uniform(lo, hi)
        k += m
    return u


def _rk4(f: Callable[[np.ndarray, float], np.ndarray], x: np.ndarray, uk: float, h: float,
         steps: int) -> np.ndarray:
    """``steps`` classical Runge-Kutta steps of ``x' = f(x, uk)``, the input held."""
    for _ in range(steps):
        k1 = f(x, uk)
        k2 = f(x + h / 2 * k1, uk)
        k3 = f(x + h / 2 * k2, uk)
        k4 = f(x + h * k3, uk)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def ph_data(n: int, seed: int, noise: float = 0.01) -> Data:
    """``(u, noisy y, clean y)`` of a pH neutralisation tank, sampled every 10 s.

    The model and parameters of Henson and Seborg (1994), "Adaptive nonlinear control
    of a pH neutralization process" (IEEE Trans. Control Systems Technology 2(3)), after
    Hall and Seborg (1989): acid (HNO3, q1 = 16.6 ml/s), buffer (NaHCO3, q2 = 0.55 ml/s)
    and base (NaOH + NaHCO3, q3: the input) streams into a well-mixed tank, here at the
    constant volume V = 2900 ml (their nominal level; the level loop is left out). The
    reaction invariants ``V Wa' = sum_i q_i (Wa_i - Wa)`` (and the same for Wb) are
    linear in the state for a held input and are integrated exactly; the pH is the root
    of ``Wa + 10^(pH-14) - 10^-pH + Wb (1 + 2 10^(pH-pK2)) / (1 + 10^(pK1-pH) +
    10^(pH-pK2)) = 0`` (pK1 = 6.35, pK2 = 10.25; bisection, the left side rises with
    pH). Stream invariants Wa1 = 3e-3, Wb1 = 0, Wa2 = -3e-2, Wb2 = 3e-2, Wa3 = -3.05e-3,
    Wb3 = 5e-5 M: at their nominal q3 = 15.6 ml/s the pH is 7.0. The input is
    multi-level random steps of q3 in [11, 21] ml/s held 10 to 50 samples (steady pH
    4.9 to 10.2: the titration curve's steep middle and both flat ends, a steady-state
    gain dpH/dq3 from 0.13 to 2.9 per ml/s, 23-fold); output noise ``noise`` times the
    output's standard deviation. Added after every change to the search: a system it
    was never developed on.
    """
    rng = np.random.default_rng(seed)
    u = _random_steps(rng, n, 11.0, 21.0, (10, 50))
    q1, q2, vol, dt, pk1, pk2 = 16.6, 0.55, 2900.0, 10.0, 6.35, 10.25
    wa_in, wb_in = np.array([3e-3, -3e-2, -3.05e-3]), np.array([0.0, 3e-2, 5e-5])
    w, ws = np.array([-4.36e-4, 5.28e-4]), np.empty((n, 2))  # the nominal steady state
    for k in range(n):
        ws[k] = w
        q = np.array([q1, q2, u[k]])
        total = q.sum()
        target = np.array([q @ wa_in, q @ wb_in]) / total  # the state it relaxes to
        w = target + (w - target) * np.exp(-total * dt / vol)
    wa, wb = ws[:, 0], ws[:, 1]
    lo, hi = np.zeros(n), np.full(n, 14.0)
    for _ in range(50):
        mid = (lo + hi) / 2
        f = (wa + 10.0 ** (mid - 14) - 10.0 ** -mid
             + wb * (1 + 2 * 10.0 ** (mid - pk2)) / (1 + 10.0 ** (pk1 - mid) + 10.0 ** (mid - pk2)))
        hi, lo = np.where(f > 0, mid, hi), np.where(f > 0, lo, mid)
    y = (lo + hi) / 2
    return u[:, None], y + noise * float(np.std(y)) * rng.normal(size=n), y


def cstr_data(n: int, seed: int, noise: float = 0.01) -> Data:
    """``(u, noisy y, clean y)`` of an exothermic CSTR, sampled every 0.1 min.

    The reactor of Morningred, Paden, Seborg and Mellichamp (1992), "An adaptive
    nonlinear predictive controller" (Chemical Engineering Science 47(4)): a first-order
    irreversible exothermic reaction A -> B with a cooling jacket,
    ``Ca' = q/V (Ca0 - Ca) - k0 Ca exp(-E/RT)``,
    ``T' = q/V (T0 - T) - dH k0 Ca exp(-E/RT) / (rho Cp)
    + rho_c Cp_c qc (1 - exp(-hA / (qc rho_c Cp_c))) (Tc0 - T) / (rho Cp V)``,
    its parameters (q = 100 l/min, V = 100 l, Ca0 = 1 mol/l, T0 = Tc0 = 350 K,
    k0 = 7.2e10 /min, E/R = 1e4 K, dH = -2e5 cal/mol, rho = rho_c = 1000 g/l,
    Cp = Cp_c = 1 cal/(g K), hA = 7e5 cal/(min K)); input the coolant flow qc, output
    the concentration Ca (0.1 mol/l at the nominal qc = 103.41 l/min). RK4, 10 steps a
    sample. The input is multi-level random steps of qc in [92, 110] l/min held 10 to
    40 samples: steady Ca from 0.066 to 0.13 mol/l, transients to 0.06 and 0.16, the
    steady-state gain rising toward 110 (past about 111 l/min the reaction dies out
    and Ca jumps to 0.96, so the range stops short of it). Output noise ``noise``
    times the output's standard deviation. Added after every change to the search: a
    system it was never developed on.
    """
    rng = np.random.default_rng(seed)
    u = _random_steps(rng, n, 92.0, 110.0, (10, 40))
    q, vol, ca0, t0, tc0, k0, e_r, dh, hA = 100.0, 100.0, 1.0, 350.0, 350.0, 7.2e10, 1e4, \
        -2e5, 7e5
    rcp = 1e3  # rho Cp = rho_c Cp_c, cal/(l K)

    def f(x: np.ndarray, qc: float) -> np.ndarray:
        r = k0 * x[0] * np.exp(-e_r / x[1])
        cool = qc * (1 - np.exp(-hA / (qc * rcp))) * (tc0 - x[1]) / vol
        return np.array([q / vol * (ca0 - x[0]) - r, q / vol * (t0 - x[1]) - dh / rcp * r + cool])

    x, y = np.array([0.1, 438.54]), np.empty(n)
    for k in range(n):
        y[k] = x[0]
        x = _rk4(f, x, float(u[k]), 0.01, 10)
    return u[:, None], y + noise * float(np.std(y)) * rng.normal(size=n), y


def dead_zone_backlash_data(n: int, seed: int, noise: float = 0.01) -> Data:
    """``(u, noisy y, clean y)`` of a dead zone, a resonance and a backlash, at 20 Hz.

    A Hammerstein-Wiener chain. The input dead zone and the output backlash are the
    models of Tao and Kokotovic (1996), "Adaptive Control of Systems with Actuator and
    Sensor Nonlinearities" (Wiley): ``v = m (u - b)`` above b, ``m (u + b)`` below -b, 0
    between (m = 1, b = 0.5: a valve or a motor that needs a push to move); between them
    a linear resonance ``wn^2 / (s^2 + 2 zeta wn s + wn^2)`` (wn = 2 pi rad/s, zeta =
    0.3) sampled with a zero-order hold; then a backlash of half-width c = 0.1 (a gear
    train): the output follows ``x - c`` while x rises past it, ``x + c`` while x falls
    past it, and holds in between. Three states (two linear, one of the backlash), both
    nonlinearities non-smooth, the backlash a memory the past outputs do not reveal
    inside its band. The input is multi-level random steps in [-2, 2] held 4 to 30
    samples (every step rings the resonance, many end inside the dead zone); output
    noise ``noise`` times the output's standard deviation. Added after every change to
    the search: a system it was never developed on.
    """
    from scipy.signal import cont2discrete

    rng = np.random.default_rng(seed)
    u = _random_steps(rng, n, -2.0, 2.0, (4, 30))
    b, c, wn, zeta = 0.5, 0.1, 2 * np.pi, 0.3
    v = np.where(u > b, u - b, np.where(u < -b, u + b, 0.0))
    ad, bd, cd, _, _ = cont2discrete((np.array([[0.0, 1.0], [-wn**2, -2 * zeta * wn]]),
                                      np.array([[0.0], [wn**2]]), np.array([[1.0, 0.0]]),
                                      np.zeros((1, 1))), 0.05, "zoh")
    x, out, y = np.zeros(2), 0.0, np.empty(n)
    for k in range(n):
        lin = float(cd[0] @ x)
        out = min(max(out, lin - c), lin + c)  # the backlash: move only when pushed
        y[k] = out
        x = ad @ x + bd[:, 0] * v[k]
    return u[:, None], y + noise * float(np.std(y)) * rng.normal(size=n), y


def _wh(n: int, seed: int) -> Data:
    return wiener_hammerstein_data(n, seed)


#: name -> (data builder, fit samples, test samples, hand-picked grid: (na, nb, nk), hidden).
SYSTEMS: dict[str, tuple[Callable[[int, int], Data], int, int,
                         list[tuple[int, int, int]], list[int]]] = {
    "narendra": (narendra_data, 1000, 2000, [(1, 1, 1), (2, 2, 1), (3, 3, 1)], [4, 6, 10]),
    "wiener_hammerstein": (_wh, 2000, 2000, [(2, 2, 1), (3, 3, 1), (4, 4, 1), (5, 5, 1)],
                           [6, 10, 15]),
    "duffing": (duffing_data, 2000, 2000, [(2, 2, 1), (3, 3, 1), (4, 4, 1)], [4, 6, 10]),
    "bouc_wen": (bouc_wen_data, 2000, 2000, [(2, 2, 1), (3, 3, 1), (4, 4, 1), (5, 5, 1)],
                 [4, 6, 10, 15]),
    "cascaded_tanks": (cascaded_tanks_data, 1024, 1024, [(1, 1, 1), (2, 2, 1), (3, 3, 1),
                                                         (4, 4, 1)], [4, 6, 10]),
    "ph": (ph_data, 2000, 2000, [(1, 1, 1), (2, 2, 1), (3, 3, 1)], [4, 6, 10]),
    "cstr": (cstr_data, 2000, 2000, [(1, 1, 1), (2, 2, 1), (3, 3, 1)], [4, 6, 10]),
    "dead_zone_backlash": (dead_zone_backlash_data, 2000, 2000,
                           [(2, 2, 1), (3, 3, 1), (4, 4, 1), (5, 5, 1)], [4, 6, 10]),
}


def _rmse(y: np.ndarray, yhat: np.ndarray) -> float:
    e = (np.asarray(y) - np.asarray(yhat))[SKIP:]
    return float(np.sqrt(np.mean(e**2))) if np.all(np.isfinite(e)) else float("inf")


def bench_system(name: str, budget: float | None = None, hand: bool = True,
                 prune: bool | None = None) -> dict[str, Any]:
    """The default search and the oracle hand-pick on system ``name`` (module doc)."""
    from diesel_ros.cli.fit import DEFAULT_BUDGET
    from diesel_ros.fitting.dataset import Experiment
    from diesel_ros.fitting.generic import fit_model
    from diesel_ros.nnsysid import NNOE, SearchSpace

    build, n_fit, n_test, orders, hidden = SYSTEMS[name]
    u, y, _ = build(n_fit, 1)
    u_t, _, y_t = build(n_test, 2)
    budget = DEFAULT_BUDGET if budget is None else budget
    t0 = time.perf_counter()
    space = SearchSpace(budget=budget)
    space = space if prune is None else replace(space, prune=prune)
    model = fit_model([Experiment(name, u, y)], ["u"], "y", "nnoe", space)
    seconds = time.perf_counter() - t0
    rep = model.report
    out: dict[str, Any] = {
        "system": name, "n_fit": n_fit, "n_test": n_test, "budget": budget,
        "search": {"seconds": round(seconds, 1),
                   "structure": {k: rep["selected"][k] for k in ("na", "nb", "nk", "hidden")},
                   "merged_starts": rep.get("merged_starts", 1),
                   "tried": rep["tried"], "skipped": len(rep["skipped"]),
                   "abandoned": rep["abandoned"],
                   "pruning": {k: v for k, v in rep.get("pruning", {}).items()
                               if k != "heldout_rmse_by_count"},
                   "test_rmse": _rmse(y_t, model.simulate(u_t, y_t))},
    }
    if hand:
        rows = []
        for na, nb, nk in orders:
            for h in hidden:
                t1 = time.perf_counter()
                net = NNOE(na, [nb], [nk], h).fit(u, y, max_iter=100)
                rows.append({"na": na, "nb": nb, "nk": nk, "hidden": h, "fpe": net.fpe_,
                             "test_rmse": _rmse(y_t, net.simulate(u_t, y_t[: net.max_lag])),
                             "seconds": round(time.perf_counter() - t1, 1)})
        best = min(rows, key=lambda r: r["test_rmse"])
        expert = min(rows, key=lambda r: r["fpe"])
        median = float(np.median([r["test_rmse"] for r in rows]))
        out["hand"] = {"best": best, "by_fpe": expert, "median_test_rmse": median, "grid": rows}
        test = out["search"]["test_rmse"]
        out["ratio"] = test / best["test_rmse"]
        out["ratio_by_fpe"] = test / expert["test_rmse"]
        out["ratio_median"] = test / median
    return out


if __name__ == "__main__":
    names = [a for a in sys.argv[1:] if not a.startswith("--")]
    budget = next((float(a.split("=", 1)[1]) for a in sys.argv[1:] if a.startswith("--budget=")),
                  None)
    for system in names or list(SYSTEMS):
        flag = "--prune" in sys.argv or ("--no-prune" not in sys.argv and None)
        print(json.dumps(bench_system(system, budget, hand="--search-only" not in sys.argv,
                                      prune=flag)), flush=True)
