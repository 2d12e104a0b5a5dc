"""The classical baseline: PI speed governor below a static smoke-limiter map.

This is what production ECUs do (docs/ENGINE.md, "Classical baseline") and what the
paper calls set-point cartography: the governor asks for the pump position that closes
the speed error, and a full-load stop compensated by boost caps it at the pump position
that keeps lambda >= lambda_min at the current speed and intake pressure,

    T(k) = min(PI(R_ref - R), T_max(R(k), P(k))),

where T_max is a 2-D table over (speed, boost pressure) built once from the engine's
pump map and interpolated bilinearly (an ECU holds a map, not the physics). Anti-windup
is conditional integration: the integrator stops while the output sits on a limit (the
pump range or the smoke limit) and the error pushes further into it, so the governor
comes off the smoke limit without the overshoot a wound-up integrator gives.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from .errors import ControlConfigError, ControlInputError


class SmokeLimiterMap:
    """T_max on a (speed, intake pressure) grid, bilinear in between, clamped outside.

    Args:
        speeds_rpm: the speed grid, strictly increasing, at least 2 points.
        pressures_kpa: the intake pressure grid, strictly increasing, at least 2 points.
        table: T_max at every (speed, pressure), shape (n_speeds, n_pressures).
    """

    def __init__(self, speeds_rpm: np.ndarray, pressures_kpa: np.ndarray, table: np.ndarray):
        self.speeds = np.asarray(speeds_rpm, dtype=float)
        self.pressures = np.asarray(pressures_kpa, dtype=float)
        self.table = np.asarray(table, dtype=float)
        if self.table.shape != (len(self.speeds), len(self.pressures)):
            raise ControlConfigError("smoke map table must be (n_speeds, n_pressures)")
        if len(self.speeds) < 2 or len(self.pressures) < 2:
            raise ControlConfigError("smoke map needs at least 2 speeds and 2 pressures")
        if np.any(np.diff(self.speeds) <= 0) or np.any(np.diff(self.pressures) <= 0):
            raise ControlConfigError("smoke map grids must be strictly increasing")
        if not np.all(np.isfinite(self.table)):
            raise ControlConfigError("smoke map values must be finite")

    @classmethod
    def from_function(
        cls,
        func: Callable[[float, float], float],
        speeds_rpm: np.ndarray | None = None,
        pressures_kpa: np.ndarray | None = None,
    ) -> SmokeLimiterMap:
        """Tabulate ``func(speed_rpm, pressure_kpa)`` (default grid: 100 rpm x 10 kPa)."""
        speeds = np.arange(600.0, 2801.0, 100.0) if speeds_rpm is None else speeds_rpm
        pressures = np.arange(80.0, 361.0, 10.0) if pressures_kpa is None else pressures_kpa
        table = np.array([[func(float(r), float(p)) for p in pressures] for r in speeds])
        return cls(speeds, pressures, np.clip(table, 0.0, 1.0))

    @classmethod
    def from_engine(cls, lambda_min: float = 1.2) -> SmokeLimiterMap:
        """Tabulate ``diesel_ros.engine.pump.smoke_limited_pump_position`` once."""
        from diesel_ros.engine.pump import smoke_limited_pump_position

        return cls.from_function(
            lambda r, p: smoke_limited_pump_position(r, p, lambda_min=lambda_min)
        )

    def __call__(self, speed_rpm: float, pressure_kpa: float) -> float:
        """Bilinear interpolation of T_max at (speed, pressure)."""
        xs, ys, t = self.speeds, self.pressures, self.table
        x = min(max(speed_rpm, xs[0]), xs[-1])
        y = min(max(pressure_kpa, ys[0]), ys[-1])
        i = min(int(np.searchsorted(xs, x, side="right")) - 1, len(xs) - 2)
        j = min(int(np.searchsorted(ys, y, side="right")) - 1, len(ys) - 2)
        fx = (x - xs[i]) / (xs[i + 1] - xs[i])
        fy = (y - ys[j]) / (ys[j + 1] - ys[j])
        top = t[i, j] * (1 - fy) + t[i, j + 1] * fy
        bottom = t[i + 1, j] * (1 - fy) + t[i + 1, j + 1] * fy
        return float(top * (1 - fx) + bottom * fx)


@dataclass(frozen=True)
class BaselineConfig:
    """Gains and limits of the governor.

    Defaults were tuned on the virtual engine (fan-law load) at Ts = 0.1 s on the
    1000 -> 1600 -> 2000 rpm steps: the fastest of a kp x ti grid with about 1 rpm of
    overshoot (kp 1e-3..2e-3 per rpm, ti 0.3..0.6 s; larger kp mostly rides the smoke
    limit, smaller ti overshoots). kp in pump position per rpm, ti in seconds.
    """

    kp: float = 1.5e-3
    ti: float = 0.4
    sample_time: float = 0.1
    pump_min: float = 0.0
    pump_max: float = 1.0
    initial_integral: float = 0.3  #: pump position the integrator starts from
    lambda_min: float = 1.2  #: of the smoke-limiter map

    def __post_init__(self) -> None:
        for name in ("kp", "ti", "sample_time", "lambda_min"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ControlConfigError(f"{name} must be finite and > 0, got {v!r}")
        if not (0.0 <= self.pump_min < self.pump_max <= 1.0):
            raise ControlConfigError("need 0 <= pump_min < pump_max <= 1")


class BaselineController:
    """PI governor with conditional-integration anti-windup, capped by the smoke map.

    Args:
        config: gains and limits (default: :class:`BaselineConfig`).
        smoke_map: T_max(speed, pressure); default the engine's pump map tabulated at
            the config's lambda_min.
    """

    def __init__(self, config: BaselineConfig | None = None,
                 smoke_map: SmokeLimiterMap | Callable[[float, float], float] | None = None):
        self.config = config or BaselineConfig()
        self.smoke_map = smoke_map if smoke_map is not None else \
            SmokeLimiterMap.from_engine(self.config.lambda_min)
        self.reset()

    def reset(self) -> None:
        """Start a new run: the integrator returns to ``initial_integral``."""
        self.integral = self.config.initial_integral
        self.limited = False

    def step(self, speed: float, intake_pressure: float, speed_ref: float) -> float:
        """Pump position for the next period from R(k), P(k) and the speed reference."""
        for name, v in (("speed", speed), ("intake_pressure", intake_pressure),
                        ("speed_ref", speed_ref)):
            if not math.isfinite(v):
                raise ControlInputError(f"{name} is not a finite number: {v!r}")
        c = self.config
        e = speed_ref - speed
        hi = min(c.pump_max, float(self.smoke_map(speed, intake_pressure)))
        lo = min(c.pump_min, hi)
        v = c.kp * e + self.integral
        command = min(max(v, lo), hi)
        pushing_out = (v > hi and e > 0) or (v < lo and e < 0)
        if not pushing_out:
            self.integral += c.kp * c.sample_time / c.ti * e
            # keep the integrator itself inside the pump range
            self.integral = min(max(self.integral, c.pump_min), c.pump_max)
        self.limited = command != v
        return command

    def control(self, k: int, output: Any, profile: Any) -> float:
        """Closed-loop form. Uses R_ref(k+1), the same one-sample preview NN_U gets."""
        return self.step(output.speed, output.intake_pressure, profile.speed(k + 1))
