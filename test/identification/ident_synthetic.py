"""Synthetic systems for the identification tests: known networks as data generators.

A module of its own (not conftest) so that test files import it by a unique name.
"""

from __future__ import annotations

import numpy as np

from diesel_ros.nnsysid import NNOE, mlp


def known_nnoe(na: int = 1, nb=(1,), nk=(1,), hidden: int = 3, seed: int = 7) -> NNOE:
    """An NNOE with fixed, stable weights and unit scaling: a known data generator."""
    net = NNOE(na, nb, nk, hidden)
    rng = np.random.default_rng(seed)
    theta = rng.uniform(-0.8, 0.8, size=net.n_params)
    W1, w2 = mlp.unpack(theta, net.n_regressors, hidden)
    w2[:-1] = np.abs(w2[:-1]) + 0.3
    if na:
        # |dF/dy| <= sum_j |w2_j| sum_k |W1_jk| = 0.8 < 1: a contraction, so the system
        # has one equilibrium and forgets its initial state (no spurious attractors).
        W1[:, :na] *= 0.8 / float(np.abs(w2[:-1]) @ np.abs(W1[:, :na]).sum(axis=1))
    n_u = len(nb)
    net.set_weights(
        theta,
        {
            "u_mean": np.zeros(n_u),
            "u_std": np.ones(n_u),
            "y_mean": np.array(0.0),
            "y_std": np.array(1.0),
        },
    )
    return net


def aprbs_like(
    n: int, n_inputs: int = 1, seed: int = 0, hold: tuple[int, int] = (2, 12)
) -> np.ndarray:
    """Random levels in [-1, 1] held for random numbers of samples."""
    rng = np.random.default_rng(seed)
    out = np.empty((n, n_inputs))
    for i in range(n_inputs):
        k = 0
        while k < n:
            h = int(rng.integers(hold[0], hold[1] + 1))
            out[k : k + h, i] = rng.uniform(-1.0, 1.0)
            k += h
    return out


def known_engine_model(delay: int = 3):
    """A DieselEngineModel of fixed networks, structured as eq. (6): a data generator."""
    from diesel_ros.identification import DieselEngineModel, SubModel

    subs = [
        SubModel("speed", ("pump_position",), known_nnoe(2, (1,), (1,), 3, seed=1)),
        SubModel("intake_pressure", ("speed",), known_nnoe(1, (1,), (1,), 3, seed=2)),
        SubModel("airflow", ("speed", "intake_pressure"), known_nnoe(0, (1, 1), (0, 0), 3, seed=3)),
        SubModel(
            "opacity",
            ("pump_position", "speed", "airflow"),
            known_nnoe(1, (1, 1, 1), (delay,) * 3, 3, seed=4),
        ),
    ]
    ranges = {
        "speed": (-3.0, 3.0),
        "intake_pressure": (-3.0, 3.0),
        "airflow": (-3.0, 3.0),
        "opacity": (-3.0, 3.0),
        "pump_position": (0.0, 1.0),
    }
    return DieselEngineModel(subs, 0.1, u_f_max_mg=150.0, signal_ranges=ranges)


def engine_record(model, n: int, seed: int, noise: float = 0.002) -> dict[str, np.ndarray]:
    """Simulate ``model`` from an APRBS pump position, with white noise on the outputs.

    The first 50 samples (the start from zero outputs) are dropped, so the record
    begins in operation like a real one.
    """
    warm = 50
    T = 0.5 + 0.5 * aprbs_like(n + warm, seed=seed)[:, 0]
    sim = model.simulate(T, {name: np.zeros(3) for name in model.submodels}, clip_margin=None)
    rng = np.random.default_rng(seed + 100)
    rec = {"pump_position": T[warm:]}
    for name in model.submodels:
        rec[name] = sim[name][warm:] + noise * rng.normal(size=n)
    return rec
