"""Published engine parameters and our own configuration of the virtual engine.

Two kinds of numbers live here and they must not be confused. ``EngineParams`` holds the
published values of the Sivertsson-Eriksson mean-value model of a 6-cylinder 6.7 L
wastegated-turbo Diesel (docs/ENGINE.md), in SI units; nobody should need to change
them. ``EngineConfig`` holds what *we* assumed because the paper's test bench is not
available: the sample time, the integrator step, the load, the pump map and its
governors, a boost limiter, the opacity model and measurement noise. Every config value is
checked on construction, so a bad YAML file fails at start-up with the field's name, not
as a NaN minutes into a run.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any


class EngineError(Exception):
    """Base of every error the ``diesel_ros.engine`` area raises on purpose."""


class EngineConfigError(EngineError, ValueError):
    """An :class:`EngineConfig` value is missing, of the wrong type or out of range."""


@dataclass(frozen=True)
class EngineParams:
    """Published values of the mean-value engine model (docs/ENGINE.md), SI units.

    Exceptions to SI, kept as published so the equations read as in the source: fuel
    ``u_f`` is in mg per cycle and cylinder, and the friction coefficients ``f1..f3`` give
    a friction mean effective pressure in bar (the model multiplies by 1e5).
    """

    # fuel and geometry
    afs: float = 14.75  #: stoichiometric air-fuel ratio AFs
    q_lhv: float = 42.9e6  #: fuel lower heating value H_lhv, J/kg
    v_d: float = 0.0067  #: displaced volume V_D, m^3
    n_cyl: int = 6  #: number of cylinders
    r_c: float = 17.2  #: compression ratio r_c
    v_is: float = 0.0143  #: intake manifold volume V_is, m^3
    v_em: float = 0.0015  #: exhaust manifold volume V_em, m^3
    v_tot: float = 1.0  #: V_tot of the exhaust temperature drop model
    # inertias
    j_e: float = 2.5  #: engine with its load J, kg m^2
    j_tc: float = 1.8695e-4  #: turbocharger J_tc, kg m^2
    # compressor
    r_comp: float = 0.0328  #: compressor radius R_c, m
    psi_max: float = 1.638  #: Psi_max of the surge/zero-flow line
    m1: float = 0.0419  #: corrected flow polynomial, kg/s
    m2: float = 0.3416  #: corrected flow polynomial, kg/s
    m3: float = 0.1918  #: corrected flow polynomial, kg/s
    w_c_norm: float = 15000.0  #: speed normalisation of N = w_c / 15000, rad/s
    eta_cmax: float = 0.7915  #: peak compressor efficiency
    phi_opt: float = 0.0598  #: flow coefficient of peak efficiency
    n_opt: float = 0.5106  #: normalised speed of peak efficiency
    q1: float = 79.2671  #: efficiency ellipse Q1
    q2: float = 0.7985  #: efficiency ellipse Q2
    q3: float = -1.4358  #: efficiency ellipse Q3
    # cylinder
    c1: float = 1.4393e-4  #: volumetric efficiency, 1/sqrt(Pa)
    c2: float = -0.0239  #: volumetric efficiency, 1/sqrt(rad/s)
    c3: float = 1.1339  #: volumetric efficiency
    isl1: float = 0.665  #: indicated efficiency shape
    isl2: float = 0.709  #: indicated efficiency shape
    isl3: float = 0.445  #: indicated efficiency shape
    gamma_cyl: float = 1.35  #: cylinder gas ratio of specific heats
    f1: float = 3.7591e-5  #: friction, bar s^2/rad^2
    f2: float = -0.0052  #: friction, bar s/rad
    f3: float = 0.7196  #: friction, bar
    lambda_min: float = 1.2  #: smoke limit of the published smoke limiter
    # exhaust temperature
    eta_sc: float = 1.2563  #: Seiliger-cycle correction
    h_tot: float = 44.6091  #: exhaust heat transfer, W/(m^3 K) with V_tot
    t_amb_r: float = 298.8639  #: reference ambient of the heat loss, K
    # turbine and wastegate
    a_t: float = 7.88e-4  #: turbine effective area A_t, m^2
    c_t1: float = 0.6859  #: turbine flow coefficient
    c_t2: float = 2.3633  #: turbine flow exponent
    r_t: float = 0.0325  #: turbine radius R_t, m
    eta_tmmax: float = 0.7075  #: peak turbine-mechanical efficiency
    c_m: float = 2.0245  #: efficiency curvature over BSR
    bsr_opt: float = 0.622  #: blade speed ratio of peak efficiency
    a_wg: float = 3.14e-4  #: wastegate area A_wg, m^2
    c_wg1: float = 0.6666  #: wastegate flow coefficient
    c_wg2: float = 5.3517  #: wastegate flow exponent
    # gas properties
    r_a: float = 287.0  #: air gas constant, J/(kg K)
    r_e: float = 286.0  #: exhaust gas constant, J/(kg K)
    cp_a: float = 1011.0  #: air cp, J/(kg K)
    cp_e: float = 1332.0  #: exhaust cp, J/(kg K)
    gamma_a: float = 1.3964  #: air ratio of specific heats
    gamma_e: float = 1.2734  #: exhaust ratio of specific heats
    # ambient and fixed temperatures/pressures
    t_amb: float = 298.4636  #: ambient temperature, K
    t_cb: float = 295.5297  #: temperature before the compressor, K
    t_im: float = 292.0892  #: intake manifold temperature (intercooled), K
    p_amb: float = 101110.0  #: ambient pressure, Pa
    p_cb: float = 99510.0  #: pressure before the compressor, Pa
    p_es: float = 105870.0  #: pressure after the turbine, Pa
    # valid envelope of the published model
    speed_min_rpm: float = 800.0
    speed_max_rpm: float = 2500.0
    p_im_min: float = 80.9e3  #: Pa
    p_im_max: float = 350e3  #: Pa
    p_em_min: float = 91e3  #: Pa
    p_em_max: float = 400e3  #: Pa
    w_tc_min: float = 500.0  #: rad/s
    w_tc_max: float = 15000.0  #: rad/s
    bsr_min: float = 0.15
    bsr_max: float = 1.1
    rated_power: float = 205e3  #: about 205 kW, W


#: ``((time_s, extra_torque_nm), ...)``: load steps, see :class:`EngineConfig`.
LoadSteps = tuple[tuple[float, float], ...]

#: Accepted range of each number in :class:`EngineConfig`: (low, high, low inclusive).
#: The high end is inclusive; ``inf`` means unbounded.
_RANGES: dict[str, tuple[float, float, bool]] = {
    "sample_time": (0.0, 10.0, False),
    "integrator_step": (0.0, 0.005, False),
    "load_a": (-1e4, 1e4, True),
    "load_b": (-1e3, 1e3, True),
    "load_c": (-10.0, 10.0, True),
    "u_f_max": (0.0, 300.0, False),
    "initial_pump_position": (0.0, 1.0, True),
    "idle_speed_rpm": (0.0, 2500.0, True),
    "idle_gain": (0.0, 10.0, True),
    "governor_breakaway_rpm": (0.0, 5000.0, False),
    "high_idle_rpm": (0.0, 5000.0, False),
    "wastegate_limit_kpa": (100.0, 350.0, True),
    "wastegate_band_kpa": (0.0, 1000.0, False),
    "opacity_max": (0.0, 100.0, True),
    "opacity_lambda_50": (0.5, 3.0, True),
    "opacity_slope": (0.0, 1.0, False),
    "opacity_lag": (0.0, 10.0, True),
    "opacity_delay": (0.0, 10.0, True),
    "noise_speed": (0.0, math.inf, True),
    "noise_intake_pressure": (0.0, math.inf, True),
    "noise_airflow": (0.0, math.inf, True),
    "noise_fuel_flow": (0.0, math.inf, True),
    "noise_opacity": (0.0, math.inf, True),
    "noise_airflow_relative": (0.0, 1.0, True),
}

_NOISE_PREFIX = "noise_"
_RELATIVE = "noise_airflow_relative"


@dataclass(frozen=True)
class EngineConfig:
    """Our assumptions for the virtual engine (not published), see docs/ENGINE.md.

    Load on the crankshaft (a dynamometer): ``M_load = a + b w + c w^2`` N m with ``w``
    in rad/s, default the fan law ``c = 0.0175``. ``load_steps`` adds a constant torque
    from a given time on: each ``(time_s, torque_nm)`` replaces the torque of the step
    before (steps do not accumulate) from the first sample at or after ``time_s``.

    Pump (see :mod:`~diesel_ros.engine.pump`): ``u_f = u_f_max * T`` mg per cycle and
    cylinder, raised by a low-idle governor below ``idle_speed_rpm`` (``idle_gain`` mg
    per rpm, 0 turns it off) so that T = 0 idles instead of stalling, and cut by a
    max-speed governor from ``governor_breakaway_rpm`` to none at ``high_idle_rpm``.

    Boost limiter (see :func:`~diesel_ros.engine.mvem.proportional_wastegate`): the
    wastegate opens in proportion to the boost above ``wastegate_limit_kpa``, fully open
    ``wastegate_band_kpa`` above it; ``wastegate_enabled = False`` keeps it closed as in
    the published model.

    Opacity (see :mod:`~diesel_ros.engine.opacity`):
    ``Op_ss = opacity_max / (1 + exp((lambda - opacity_lambda_50) / opacity_slope))``,
    then a first-order lag ``opacity_lag`` s and a transport delay ``opacity_delay`` s.

    Noise: white Gaussian noise with the given standard deviation on each published
    output (units of :class:`~diesel_ros.engine.plant.PlantOutput`), drawn from a
    generator seeded with ``noise_seed``; the state is never perturbed.
    """

    sample_time: float = 0.1  #: Ts, s
    integrator_step: float = 0.002  #: longest RK4 sub-step, s (stable to about 5 ms)
    load_a: float = 0.0  #: N m
    load_b: float = 0.0  #: N m s/rad
    load_c: float = 0.0175  #: N m s^2/rad^2 (fan law)
    load_steps: LoadSteps = ()  #: ((time_s, extra_torque_nm), ...)
    u_f_max: float = 150.0  #: fuel at full pump travel, mg/cycle/cylinder
    initial_pump_position: float = 0.3  #: T held before sample 0, 0..1
    idle_speed_rpm: float = 850.0  #: low-idle governor set point, rpm
    idle_gain: float = 0.5  #: low-idle governor gain, mg/cycle/cylinder per rpm
    governor_breakaway_rpm: float = 2450.0  #: max-speed governor starts to cut fuel, rpm
    high_idle_rpm: float = 2650.0  #: max-speed governor has cut all fuel, rpm
    wastegate_enabled: bool = True  #: boost limiter on (False: always closed)
    wastegate_limit_kpa: float = 300.0  #: boost where the wastegate cracks open, kPa
    wastegate_band_kpa: float = 30.0  #: boost rise from cracked to fully open, kPa
    opacity_max: float = 60.0  #: opacity of a rich mixture, %
    opacity_lambda_50: float = 1.25  #: lambda of half the maximum opacity
    opacity_slope: float = 0.05  #: width of the smoke transition in lambda
    opacity_lag: float = 0.2  #: first-order lag of exhaust mixing and sensor, s
    opacity_delay: float = 0.3  #: exhaust transport delay to the opacimeter, s
    noise_speed: float = 0.0  #: std, rpm
    noise_intake_pressure: float = 0.0  #: std, kPa
    noise_airflow: float = 0.0  #: std, kg/s
    noise_fuel_flow: float = 0.0  #: std, kg/s
    noise_opacity: float = 0.0  #: std, %
    #: extra airflow noise std as a fraction of the reading (sensors quote % of reading)
    noise_airflow_relative: float = 0.0
    noise_seed: int = 0  #: seed of the noise generator (``reset(seed)`` overrides)

    def __post_init__(self) -> None:
        for name, (low, high, low_inclusive) in _RANGES.items():
            value = _number(name, getattr(self, name))
            above = value >= low if low_inclusive else value > low
            if not (above and value <= high):
                low_bracket = "[" if low_inclusive else "("
                raise EngineConfigError(
                    f"{name} must lie in {low_bracket}{low:g}, {high:g}], got {value!r}"
                )
            object.__setattr__(self, name, value)
        object.__setattr__(self, "load_steps", _load_steps(self.load_steps))
        if not isinstance(self.wastegate_enabled, bool):
            raise EngineConfigError(
                f"wastegate_enabled must be true or false, got {self.wastegate_enabled!r}"
            )
        seed = self.noise_seed
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise EngineConfigError(f"noise_seed must be an integer >= 0, got {seed!r}")
        self._check_relations()

    def _check_relations(self) -> None:
        if self.integrator_step > self.sample_time:
            raise EngineConfigError(
                f"integrator_step ({self.integrator_step} s) must not exceed "
                f"sample_time ({self.sample_time} s)"
            )
        if self.high_idle_rpm <= self.governor_breakaway_rpm:
            raise EngineConfigError(
                f"high_idle_rpm ({self.high_idle_rpm}) must exceed "
                f"governor_breakaway_rpm ({self.governor_breakaway_rpm})"
            )
        if self.governor_breakaway_rpm <= self.idle_speed_rpm:
            raise EngineConfigError(
                f"governor_breakaway_rpm ({self.governor_breakaway_rpm}) must exceed "
                f"idle_speed_rpm ({self.idle_speed_rpm})"
            )

    @property
    def substeps(self) -> int:
        """RK4 sub-steps per sample: the fewest whose length is <= ``integrator_step``."""
        return max(1, math.ceil(self.sample_time / self.integrator_step - 1e-9))

    @property
    def noise_std(self) -> dict[str, float]:
        """Output signal name -> noise standard deviation, in PlantOutput's order."""
        return {
            name.removeprefix(_NOISE_PREFIX): getattr(self, name)
            for name in self.field_names()
            if name.startswith(_NOISE_PREFIX) and name not in ("noise_seed", _RELATIVE)
        }

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        """The keys :meth:`from_mapping` accepts."""
        return tuple(f.name for f in fields(cls))

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any]) -> EngineConfig:
        """Build a config from a mapping (YAML, ROS parameters); defaults fill the rest.

        Unknown keys are rejected, not ignored, so that a misspelt parameter fails
        loudly instead of silently running with its default.
        """
        if not isinstance(values, Mapping):
            raise EngineConfigError(f"engine config must be a mapping, got {type(values).__name__}")
        known = cls.field_names()
        unknown = sorted(str(k) for k in values if k not in known)
        if unknown:
            raise EngineConfigError(
                f"unknown engine config key(s): {', '.join(unknown)} (known: {', '.join(known)})"
            )
        return cls(**dict(values))


def _number(name: str, value: object) -> float:
    """``value`` as a finite float, or :class:`EngineConfigError` naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise EngineConfigError(f"{name} must be a number, got {type(value).__name__} {value!r}")
    number = float(value)
    if not math.isfinite(number):
        raise EngineConfigError(f"{name} must be finite, got {value!r}")
    return number


def _load_steps(value: object) -> LoadSteps:
    """Validated load steps as a tuple of (time_s, torque_nm) float pairs."""
    if not isinstance(value, list | tuple):
        raise EngineConfigError(
            f"load_steps must be a list of [time_s, torque_nm] pairs, got {type(value).__name__}"
        )
    steps: list[tuple[float, float]] = []
    for i, step in enumerate(value):
        if not isinstance(step, list | tuple) or len(step) != 2:
            raise EngineConfigError(
                f"load_steps[{i}] must be a [time_s, torque_nm] pair, got {step!r}"
            )
        time_s = _number(f"load_steps[{i}] time", step[0])
        torque = _number(f"load_steps[{i}] torque", step[1])
        if time_s < 0.0 or abs(torque) > 1e4:
            raise EngineConfigError(
                f"load_steps[{i}] needs time >= 0 s and |torque| <= 1e4 N m, got {step!r}"
            )
        if steps and time_s <= steps[-1][0]:
            raise EngineConfigError(f"load_steps times must increase, got {time_s} at [{i}]")
        steps.append((time_s, torque))
    return tuple(steps)
