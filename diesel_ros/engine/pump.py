"""The injection pump: pump map, governors and the smoke limiter.

The paper's only input is the pump position T, and its eq. (3) says the fuel flow is a
function of T and the speed R. Our assumption for that map (docs/ENGINE.md) is the
simplest one: fuel per cycle and cylinder proportional to travel,
``u_f = u_f_max * T``, so ``mdot_f = 1e-6 u_f w n_cyl / (4 pi)`` grows with speed through
the number of injections per second.

A mechanical pump also has governors, and so does ours (our assumption too): below the
idle speed a low-idle governor adds fuel by itself, so that releasing the pedal (T = 0)
idles the engine instead of stalling it, and above the breakaway speed a max-speed
governor cuts fuel, so that full travel cannot overspeed it. :func:`injected_fuel` is
what the virtual engine injects; :func:`fuel_mass_flow` is the pump map alone, which is
the same between the idle and the breakaway speeds (about T = 0.12 to 0.95 with the fan
load).

The smoke limiter is the production-ECU baseline (docs/ENGINE.md): the most fuel the
air in the cylinders can burn at ``lambda_min``, from speed and boost.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple

from diesel_ros.engine.mvem import cylinder_air_flow
from diesel_ros.engine.params import EngineConfig, EngineParams

RPM_TO_RAD_S = math.pi / 30.0

_DEFAULT_PARAMS = EngineParams()
_DEFAULT_CONFIG = EngineConfig()


def pump_fuel(pump_position: float, u_f_max_mg: float) -> float:
    """Pump map, our assumption: fuel in mg per cycle and cylinder, ``u_f_max * T``."""
    return u_f_max_mg * pump_position


def idle_governor_fuel(speed_rpm: float, idle_speed_rpm: float, idle_gain: float) -> float:
    """Fuel the low-idle governor adds below ``idle_speed_rpm``, mg/cycle/cylinder.

    Proportional (``idle_gain`` mg per rpm of droop below the set point), zero above it.
    """
    return max(0.0, idle_gain * (idle_speed_rpm - speed_rpm))


def max_speed_fuel(
    speed_rpm: float, u_f_max_mg: float, breakaway_rpm: float, high_idle_rpm: float
) -> float:
    """Most fuel the max-speed governor lets through, mg/cycle/cylinder.

    Full fuel up to the breakaway speed, then falling linearly to none at the high-idle
    speed: the engine cannot overspeed whatever T and the load.
    """
    if speed_rpm <= breakaway_rpm:
        return u_f_max_mg
    return u_f_max_mg * max(0.0, (high_idle_rpm - speed_rpm) / (high_idle_rpm - breakaway_rpm))


def injected_fuel(pump_position: float, speed_rpm: float, config: EngineConfig) -> float:
    """What the virtual engine injects, mg/cycle/cylinder.

    The pump map, raised to the low-idle governor's fuel below idle and lowered to the
    max-speed governor's limit above breakaway.
    """
    u_f = max(
        pump_fuel(pump_position, config.u_f_max),
        idle_governor_fuel(speed_rpm, config.idle_speed_rpm, config.idle_gain),
    )
    return min(
        u_f,
        max_speed_fuel(
            speed_rpm, config.u_f_max, config.governor_breakaway_rpm, config.high_idle_rpm
        ),
    )


class FuelConstants(NamedTuple):
    """The pump and governor settings :func:`fuel_per_cycle` uses, speeds in rad/s."""

    u_max: float  #: fuel at full travel, mg/cycle/cylinder
    gain: float  #: low-idle governor, mg per rad/s of droop
    w_idle: float
    w_break: float
    w_high: float
    cut: float  #: max-speed governor slope, mg per rad/s


def fuel_constants(config: EngineConfig) -> FuelConstants:
    """:class:`FuelConstants` of a configuration."""
    u_max = config.u_f_max
    w_break = config.governor_breakaway_rpm * RPM_TO_RAD_S
    w_high = config.high_idle_rpm * RPM_TO_RAD_S
    return FuelConstants(
        u_max=u_max,
        gain=config.idle_gain / RPM_TO_RAD_S,
        w_idle=config.idle_speed_rpm * RPM_TO_RAD_S,
        w_break=w_break,
        w_high=w_high,
        cut=u_max / (w_high - w_break),
    )


def fuel_per_cycle(pump_position: float, w: float, f: FuelConstants) -> float:
    """:func:`injected_fuel` with the three laws inlined, speed ``w`` in rad/s.

    The integrator runs it compiled four times per sub-step (numba-compatible, like
    :func:`~diesel_ros.engine.mvem.signals`); ``test_pump`` checks it against
    :func:`injected_fuel`.
    """
    u_f = f.u_max * pump_position
    idle = f.gain * (f.w_idle - w)
    if idle > u_f:
        u_f = idle
    cap = f.u_max if w <= f.w_break else f.cut * (f.w_high - w)
    if u_f > cap:
        u_f = cap if cap > 0.0 else 0.0
    return u_f


def make_fuel_law(config: EngineConfig) -> Callable[[float, float], float]:
    """:func:`fuel_per_cycle` as a function of (pump position, speed in rad/s)."""
    f = fuel_constants(config)

    def fuel_law(pump_position: float, w: float) -> float:
        return fuel_per_cycle(pump_position, w, f)

    return fuel_law


def fuel_mass_flow(
    pump_position: float, speed_rpm: float, u_f_max_mg: float, n_cyl: int = _DEFAULT_PARAMS.n_cyl
) -> float:
    """Fuel mass flow of the pump map, kg/s: ``1e-6 u_f w n_cyl / (4 pi)``, eq. (3).

    ``u_f = u_f_max_mg * pump_position``; ``w`` is the speed in rad/s (one injection per
    cylinder every two revolutions). The idle governor is not included.
    """
    u_f = pump_fuel(pump_position, u_f_max_mg)
    return 1e-6 * u_f * (speed_rpm * RPM_TO_RAD_S) * n_cyl / (4.0 * math.pi)


def smoke_limited_pump_position(
    speed_rpm: float,
    intake_pressure_kpa: float,
    lambda_min: float = 1.2,
    params: EngineParams = _DEFAULT_PARAMS,
    config: EngineConfig = _DEFAULT_CONFIG,
) -> float:
    """Largest pump position whose fuel keeps ``lambda >= lambda_min``, clipped to [0, 1].

    From the cylinder air flow ``eta_vol p_im w V_D / (4 pi R_a T_im)`` at this speed and
    boost, the fuel limit is ``u_f,max = 4 pi 1e6 mdot_ci / (w AFs lambda_min n_cyl)``
    (docs/ENGINE.md), divided by the pump map's full-travel fuel.
    """
    if not lambda_min > 0.0:
        raise ValueError(f"lambda_min must be > 0, got {lambda_min!r}")
    w = speed_rpm * RPM_TO_RAD_S
    if not w > 0.0:
        return 0.0
    mdot_ci = cylinder_air_flow(params, intake_pressure_kpa * 1e3, w)
    u_f_limit = 4.0 * math.pi * 1e6 * mdot_ci / (w * params.afs * lambda_min * params.n_cyl)
    return min(1.0, max(0.0, u_f_limit / config.u_f_max))
