"""Cost of one controller sample against bare eq. (21) and against the NMPC's solve.

The controller's per-sample work is: input checks, history, the d-1 step opacity
prediction with its sensitivity and dR/dT from a direct model of the paper's structure
(6), the forward pass and dU/dW of NN_U, and eq. (21), learning on (the compiled step of
:mod:`diesel_ros.control.kernels`; ``DIESEL_ROS_JIT=0`` times the numpy reference).

Two references, each timed in the same run:

* the bare numpy arithmetic of eq. (21) for the same number of weights, written the
  plain way (two rank-one updates with ``np.outer``, one weight step), interleaved
  sample by sample so that both see the same machine load;
* the NMPC (compare's route: SQP, daqp, compiled functions) on the shipped model, closed
  loop on the neural plant over the paper's Fig. 11 accelerations, beside NN_U learning
  on the same loop: both timed in CPU time of the calling thread (``time.thread_time``,
  as the NMPC counts its solves), in alternating passes. Issue 17's bar: NN_U's median at
  most 1/20 of the NMPC's (``nmpc_over_neural_median`` >= 20).

Figures are noisy on a shared machine: compare the ratios, not the absolute numbers,
across machines.
"""

from __future__ import annotations

import time
from pathlib import Path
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


def bench_against_nmpc(model_dir: Path | str | None = None, passes: int = 3,
                       eta_op: float = 0.8,
                       nmpc_weights: tuple[float, ...] = (0.3, 3.0)) -> dict[str, Any]:
    """NN_U's per-sample CPU time beside the NMPC's on the same closed loop and model.

    ``passes`` alternating passes of the Fig. 11 profile for each (NN_U learning at
    ``eta_op``; the NMPC at each of ``nmpc_weights``, its first samples after a reference
    step included, where its solves are hardest). The NMPC's time is its own count of
    each sample's solves (``solve_cpu_ms``), NN_U's the same clock around
    ``NeuralController.step`` (the references are read from the profile outside it, as
    the NMPC's count leaves its own bookkeeping out).
    """
    from diesel_ros.control.nmpc import NmpcConfig, NmpcController
    from diesel_ros.identification import load_model
    from diesel_ros.identification.plant import NeuralEnginePlant
    from diesel_ros.signals.reference import acceleration_profile
    from diesel_ros.system.share import default_model

    model = load_model(Path(model_dir) if model_dir is not None else default_model())
    profile = acceleration_profile(model.sample_time)
    neural = NeuralController(NeuralDirectModel(model), ControllerConfig(eta_op=eta_op))
    nn_ms: list[float] = []
    nmpc_ms: list[float] = []
    route = ""
    clock = time.thread_time
    for _ in range(passes):
        plant = NeuralEnginePlant(model, model.sample_time, 0.3)
        y = plant.reset()
        neural.reset()
        for k in range(profile.n_samples):
            refs = ReferenceWindow.from_profile(profile, k, neural.delay)  # the node's inputs
            t0 = clock()
            command, _ = neural.step(y.speed, y.airflow, y.opacity, refs, y.intake_pressure)
            nn_ms.append(1e3 * (clock() - t0))
            y = plant.step(command)
        for w in nmpc_weights:
            probe = NmpcController(model, NmpcConfig(opacity_weight=w))
            t_init = probe.steady_pump(profile.speed(0))
            ctrl = NmpcController(model, NmpcConfig(opacity_weight=w, init_command=t_init))
            route = ctrl.route
            ctrl.reset()
            plant = NeuralEnginePlant(model, model.sample_time, t_init)
            y = plant.reset()
            for k in range(profile.n_samples):
                y = plant.step(ctrl.control(k, y, profile))
            nmpc_ms += list(ctrl.solve_cpu_ms)
    nn_median = float(np.median(nn_ms))
    nmpc_median = float(np.median(nmpc_ms))
    return {
        "nmpc_route": route,
        "samples": {"neural": len(nn_ms), "nmpc": len(nmpc_ms)},
        "neural_cpu_us_median": 1e3 * nn_median,
        "neural_cpu_us_p99": 1e3 * float(np.percentile(nn_ms, 99)),
        "nmpc_cpu_us_median": 1e3 * nmpc_median,
        "nmpc_cpu_us_p99": 1e3 * float(np.percentile(nmpc_ms, 99)),
        "nmpc_over_neural_median": nmpc_median / nn_median,
        "bar_nmpc_over_neural_at_least": 20.0,
        "meets_bar": nmpc_median / nn_median >= 20.0,
    }


def bench_control_step_and_nmpc() -> dict[str, Any]:
    """``make bench``'s section: :func:`bench_control_step`, then :func:`bench_against_nmpc`."""
    return {**bench_control_step(), "against_nmpc": bench_against_nmpc()}


def main() -> None:
    """``python -m diesel_ros.benchmarks.control_step``: print the section's figures."""
    import json

    print(json.dumps(bench_control_step_and_nmpc(), indent=2))


if __name__ == "__main__":
    main()
