"""A ROS-free closed loop: plant, controller and reference profile, sample by sample.

Used by tests and tuning, and the pattern the ROS nodes follow: at sample k the plant's
output y(k) and the profile go to ``controller.control(k, y(k), profile)``, the command
T(k) comes back and is held by ``plant.step(T(k))`` for one period, giving y(k+1).
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

from diesel_ros.engine.plant import Plant, PlantOutput


class ClosedLoopController(Protocol):
    """What the runner (and a node) needs of a controller."""

    def reset(self) -> None:
        """Begin a new run (a learning controller keeps what it learned)."""
        ...

    def control(self, k: int, output: PlantOutput, profile: Any) -> float:
        """T(k) from y(k) and the reference profile."""
        ...


_SIGNALS = ("speed", "intake_pressure", "airflow", "fuel_flow", "opacity")


def run_closed_loop(
    plant: Plant,
    controller: ClosedLoopController,
    profile: Any,
    n_samples: int | None = None,
    *,
    seed: int | None = None,
) -> dict[str, np.ndarray]:
    """Run ``n_samples`` samples (default: the profile's length) and return the traces.

    Keys: ``time`` (s), the five plant outputs (PlantOutput names), ``pump_position``
    (T(k) applied over [k, k+1]), ``speed_ref`` and ``opacity_ref`` (R_ref(k),
    Op_ref(k), aligned with the outputs of sample k); for a controller that exposes
    ``last_diagnostics`` also ``speed_error_sq``, ``opacity_error_sq_weighted``,
    ``opacity_predicted``, ``update_norm`` and ``trace_p``. ``controller.reset()`` is
    called first; the plant is reset with ``seed``.
    """
    n = int(n_samples if n_samples is not None else profile.n_samples)
    out: dict[str, np.ndarray] = {s: np.empty(n) for s in _SIGNALS}
    for key in ("pump_position", "speed_ref", "opacity_ref"):
        out[key] = np.empty(n)
    diag_keys = ("speed_error_sq", "opacity_error_sq_weighted", "opacity_predicted",
                 "update_norm", "trace_p")
    has_diag = hasattr(controller, "last_diagnostics")
    if has_diag:
        for key in diag_keys:
            out[key] = np.empty(n)
    controller.reset()
    y = plant.reset(seed=seed)
    for k in range(n):
        command = controller.control(k, y, profile)
        for s in _SIGNALS:
            out[s][k] = getattr(y, s)
        out["pump_position"][k] = command
        out["speed_ref"][k] = profile.speed(k)
        out["opacity_ref"][k] = profile.opacity(k)
        if has_diag:
            diag = getattr(controller, "last_diagnostics", None)
            for key in diag_keys:
                out[key][k] = getattr(diag, key)
        if k + 1 < n:
            y = plant.step(command)
    out["time"] = np.arange(n) * float(plant.sample_time)
    return out


def train_online(
    plant: Plant,
    controller: ClosedLoopController,
    profile: Any,
    passes: int,
    *,
    seed: int | None = None,
) -> list[dict[str, np.ndarray]]:
    """Run ``profile`` ``passes`` times with the same (learning) controller.

    The plant is reset before each pass (seed ``seed + i`` when a seed is given), the
    controller keeps its weights and P: the repeated online training of paper section
    3.2. Returns each pass's traces.
    """
    runs = []
    for i in range(int(passes)):
        runs.append(run_closed_loop(plant, controller, profile,
                                    seed=None if seed is None else seed + i))
    return runs
