"""Limp-home law: what the engine applies while its controller's command is stale.

A production ECU that loses its torque request (a CAN timeout) does not keep the last
request forever: it falls back to a governor of its own until the request returns. Ours,
used by the realtime engine node's command watchdog, is

    T(k) = min(PI(R_hold - R(k)), T_max(R(k), P(k)), pump_max),

a PI speed governor holding ``R_hold`` under the smoke-limiter map T_max (lambda >=
lambda_min) and a pump ceiling, where ``R_hold`` is the speed at the moment the command
went stale, clipped to [hold_min_rpm, hold_max_rpm]. The integrator starts from the last
applied command, so taking over is bumpless; when the command returns the controller's
value is applied again as it is (the controller owns its own continuity). The governor
is :class:`~diesel_ros.control.baseline.BaselineController` with a fixed reference and a
lower pump ceiling: the same anti-windup and the same smoke map as the baseline.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from .baseline import BaselineConfig, BaselineController, SmokeLimiterMap
from .errors import ControlConfigError, ControlInputError

__all__ = ["LimpHome", "LimpHomeConfig"]


@dataclass(frozen=True)
class LimpHomeConfig:
    """Bounds and gains of the limp-home governor (speeds in rpm, kp per rpm, ti in s)."""

    hold_min_rpm: float = 800.0  #: never hold below this (about the low idle)
    hold_max_rpm: float = 2200.0  #: never hold above this, whatever the speed at the fault
    pump_max: float = 0.8  #: pump ceiling while limping, below full travel
    kp: float = 1.0e-3
    ti: float = 0.6
    lambda_min: float = 1.3  #: smoke map richness limit while limping (leaner than 1.2)
    sample_time: float = 0.1

    def __post_init__(self) -> None:
        for name in ("hold_min_rpm", "hold_max_rpm", "pump_max", "kp", "ti",
                     "lambda_min", "sample_time"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ControlConfigError(f"limp-home {name} must be finite and > 0, got {v!r}")
        if self.hold_min_rpm >= self.hold_max_rpm:
            raise ControlConfigError("limp-home needs hold_min_rpm < hold_max_rpm")
        if self.pump_max > 1.0:
            raise ControlConfigError("limp-home pump_max must be in (0, 1]")


class LimpHome:
    """The fallback governor; :meth:`engage` at each stale episode, then :meth:`step`.

    Args:
        config: bounds and gains (default :class:`LimpHomeConfig`).
        smoke_map: T_max(speed, pressure); default the engine's map at ``lambda_min``.
    """

    def __init__(self, config: LimpHomeConfig | None = None,
                 smoke_map: SmokeLimiterMap | None = None) -> None:
        self.config = config or LimpHomeConfig()
        c = self.config
        self._pi_config = BaselineConfig(kp=c.kp, ti=c.ti, sample_time=c.sample_time,
                                         pump_min=0.0, pump_max=c.pump_max,
                                         lambda_min=c.lambda_min)
        self._pi = BaselineController(
            self._pi_config, smoke_map or SmokeLimiterMap.from_engine(c.lambda_min))
        self.hold_speed = c.hold_min_rpm
        self.engaged = False

    def engage(self, speed: float, last_command: float) -> float:
        """Take over at ``speed`` (rpm) from ``last_command``; returns the speed held."""
        for name, v in (("speed", speed), ("last_command", last_command)):
            if not math.isfinite(v):
                raise ControlInputError(f"limp-home {name} is not a finite number: {v!r}")
        c = self.config
        self.hold_speed = min(max(speed, c.hold_min_rpm), c.hold_max_rpm)
        start = min(max(last_command, 0.0), c.pump_max)
        self._pi.config = replace(self._pi_config, initial_integral=start)
        self._pi.reset()
        self.engaged = True
        return self.hold_speed

    def step(self, speed: float, intake_pressure: float) -> float:
        """Pump position in [0, pump_max] for the next period from R(k) and P(k).

        A non-finite measurement holds the governor's integrator (the last value it
        would apply) rather than raising: the fallback itself must never fail.
        """
        if not self.engaged:
            raise ControlInputError("limp-home step() before engage()")
        if not (math.isfinite(speed) and math.isfinite(intake_pressure)):
            return float(self._pi.integral)
        return self._pi.step(speed, intake_pressure, self.hold_speed)

    def release(self) -> None:
        """The controller's command is back: stop governing until the next engage."""
        self.engaged = False
