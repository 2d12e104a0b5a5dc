"""The four-state mean-value engine model (MVEM) of VIRTUAL_ENGINE.md.

States: engine speed ``w`` (rad/s), intake and exhaust manifold pressures ``p_im``,
``p_em`` (Pa) and turbocharger speed ``w_tc`` (rad/s). The sub-models (compressor,
cylinder air, indicated efficiency, friction and pumping, exhaust temperature, turbine,
wastegate) are the published Sivertsson-Eriksson equations; only the guards are ours.
The published code has none, and an integrator that wanders a little off the map
(a fuel cut at low speed, a compressor near its zero-flow line) must still get finite,
physically signed numbers:

- the square roots of the flow laws, ``sqrt(1 - (Pi_c/Pi_cmax)^2)`` and
  ``sqrt(1 - Pi_t^c)``, are smoothed near zero (a C1 quadratic below 1 % of their range)
  so their infinite slope at zero flow does not make the manifolds infinitely stiff for
  a fixed-step integrator; at and past zero flow (``Pi_c >= Pi_cmax``, ``Pi_t >= 1``)
  the flow is zero, never reversed;
- the compressor and turbine efficiencies are bounded below (``ETA_C_MIN``,
  ``ETA_TM_MIN``) so power never divides by a vanishing or negative efficiency;
- the compressor never absorbs negative power (``Pi_c < 1`` counts as ``Pi_c = 1``),
  the indicated efficiency never goes negative, and speeds and pressures used inside
  ratios and roots are floored at small positive values.

Speed uses ``dw/dt = (M - M_load) / J``, the published ``(P_ice - P_load) / (w J)`` with
``P = M w`` cancelled, so it stays regular as ``w`` goes to zero.

The evaluation is scalar Python with :mod:`math`: the integrator calls it four times per
2 ms sub-step with four scalars, where numpy's per-call overhead would cost more than
the arithmetic (about 2 us per call in plain Python).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple, Protocol

from diesel_ros.engine.params import EngineParams

#: Lower bound of the compressor efficiency used in the power equation.
ETA_C_MIN = 0.2
#: Lower bound of the turbine-mechanical efficiency.
ETA_TM_MIN = 0.1
#: Smallest speeds and pressures used inside roots and ratios.
W_FLOOR = 1.0  # rad/s
W_TC_FLOOR = 10.0  # rad/s
P_FLOOR = 1.0e3  # Pa
#: Below this argument the flow-law square roots are replaced by a C1 quadratic.
SQRT_SMOOTH = 0.01

#: (pump_position 0..1, engine speed rad/s) -> injected fuel, mg per cycle and cylinder.
FuelLaw = Callable[[float, float], float]
#: intake manifold pressure Pa -> wastegate opening 0..1.
WastegateLaw = Callable[[float], float]
#: Load torque coefficients (a, b, c) of ``M_load = a + b w + c w^2``, N m with w in rad/s.
Load = tuple[float, float, float]


class State(NamedTuple):
    """The model state, SI units."""

    w: float  #: engine speed, rad/s
    p_im: float  #: intake manifold pressure, Pa
    p_em: float  #: exhaust manifold pressure, Pa
    w_tc: float  #: turbocharger speed, rad/s


class OperatingPoint(NamedTuple):
    """Every algebraic signal of the model at one state and input (SI units)."""

    dw: float  #: rad/s^2
    dp_im: float  #: Pa/s
    dp_em: float  #: Pa/s
    dw_tc: float  #: rad/s^2
    u_f: float  #: injected fuel, mg/cycle/cylinder
    u_wg: float  #: wastegate opening, 0..1
    mdot_c: float  #: compressor (inlet air) flow, kg/s
    mdot_ci: float  #: cylinder air flow, kg/s
    mdot_f: float  #: fuel flow, kg/s
    mdot_t: float  #: turbine flow, kg/s
    mdot_wg: float  #: wastegate flow, kg/s
    lambda_: float  #: air-fuel equivalence ratio (inf without fuel)
    torque: float  #: engine brake torque M, N m
    load_torque: float  #: N m
    t_em: float  #: exhaust manifold temperature, K
    pi_c: float  #: compressor pressure ratio
    pi_t: float  #: turbine pressure ratio p_es/p_em
    eta_c: float  #: compressor efficiency (bounded)
    eta_tm: float  #: turbine-mechanical efficiency (bounded)
    bsr: float  #: blade speed ratio (inf at zero expansion)
    power_c: float  #: compressor power, W
    power_t: float  #: turbine power, W


class Rhs(Protocol):
    """The model function at one state and input.

    Returns ``(dw, dp_im, dp_em, dw_tc, lambda)``: the derivatives, plus the air-fuel
    ratio the opacity model needs every sub-step and would otherwise cost a second
    evaluation; with ``full=True`` every signal as an :class:`OperatingPoint`.
    """

    def __call__(
        self,
        w: float,
        p_im: float,
        p_em: float,
        w_tc: float,
        pump_position: float,
        load_a: float,
        load_b: float,
        load_c: float,
        full: bool = False,
    ) -> tuple[float, float, float, float, float] | OperatingPoint: ...


def smooth_sqrt(x: float, x0: float = SQRT_SMOOTH) -> float:
    """``sqrt(x)`` for ``x >= x0``, a C1 quadratic through 0 below, 0 for ``x <= 0``.

    The quadratic ``sqrt(x0)/2 (3 x/x0 - (x/x0)^2)`` matches value and slope at ``x0``
    and has the finite slope ``1.5/sqrt(x0)`` at zero flow.
    """
    if x >= x0:
        return math.sqrt(x)
    if x <= 0.0:
        return 0.0
    r = x / x0
    return 0.5 * math.sqrt(x0) * (3.0 * r - r * r)


def cylinder_air_flow(params: EngineParams, p_im: float, w: float) -> float:
    """Air into the cylinders, kg/s: ``eta_vol p_im w V_D / (4 pi R_a T_im)``."""
    p_im = max(p_im, P_FLOOR)
    w = max(w, 0.0)
    eta_vol = params.c1 * math.sqrt(p_im) + params.c2 * math.sqrt(w) + params.c3
    return eta_vol * p_im * w * params.v_d / (4.0 * math.pi * params.r_a * params.t_im)


def closed_wastegate(p_im: float) -> float:
    """The published model's wastegate: always closed."""
    return 0.0


def proportional_wastegate(limit_pa: float, band_pa: float) -> WastegateLaw:
    """Our boost limiter: closed up to ``limit_pa``, fully open ``band_pa`` above it.

    A spring-loaded actuator fed with boost pressure opens in proportion to the boost
    above its cracking pressure. Without it the published model leaves its valid
    envelope (p_im, p_em, w_tc) from about T = 0.8 with u_f,max = 150 mg.
    """
    if math.isinf(band_pa):
        return closed_wastegate

    def law(p_im: float) -> float:
        opening = (p_im - limit_pa) / band_pa
        return 0.0 if opening < 0.0 else (1.0 if opening > 1.0 else opening)

    return law


def build_rhs(params: EngineParams, fuel_law: FuelLaw, wastegate_law: WastegateLaw) -> Rhs:
    """Bind the parameters into a fast model function (see :class:`Rhs`).

    The parameters are copied into closure variables once, because attribute look-ups
    would dominate a function this small.
    """
    P = params
    afs, q_lhv, v_d, n_cyl, r_c = P.afs, P.q_lhv, P.v_d, P.n_cyl, P.r_c
    k_is = P.r_a * P.t_im / P.v_is
    k_em_r, v_em = P.r_e, P.v_em
    j_e, j_tc = P.j_e, P.j_tc
    four_pi = 4.0 * math.pi
    # compressor
    p_cb, t_cb = P.p_cb, P.t_cb
    sqrt_theta = math.sqrt(P.t_cb / P.t_amb)
    flow_scale = (P.p_cb / P.p_amb) / sqrt_theta
    g_a = P.gamma_a
    exp_cmax = g_a / (g_a - 1.0)
    exp_c = (g_a - 1.0) / g_a
    k_cmax = P.r_comp**2 * P.psi_max / (2.0 * P.cp_a * t_cb)
    m1, m2, m3, n_norm = P.m1, P.m2, P.m3, P.w_c_norm
    k_phi = P.r_a * t_cb / (8.0 * P.r_comp**3 * p_cb)
    eta_cmax, phi_opt, n_opt, q1, q2, q3 = P.eta_cmax, P.phi_opt, P.n_opt, P.q1, P.q2, P.q3
    cpa_tcb = P.cp_a * t_cb
    # cylinder
    c1, c2, c3 = P.c1, P.c2, P.c3
    k_ci = v_d / (four_pi * P.r_a * P.t_im)
    a_isl = (P.isl2 - P.isl1) / (-(P.isl3**2))
    b_isl = -2.0 * a_isl * P.isl3
    isl1 = P.isl1
    otto = 1.0 - r_c ** (1.0 - P.gamma_cyl)
    k_ig = n_cyl * q_lhv * 1e-6
    f1, f2, f3 = P.f1, P.f2, P.f3
    k_fuel = 1e-6 * n_cyl / four_pi
    # exhaust temperature
    exp_em = 1.0 - 1.0 / g_a
    rc_pow = r_c ** (1.0 - g_a)
    t_im_rc = P.t_im * r_c ** (g_a - 1.0)
    eta_sc, cp_a, cp_e = P.eta_sc, P.cp_a, P.cp_e
    t_amb_r, h_v = P.t_amb_r, P.h_tot * P.v_tot
    # turbine and wastegate
    p_es = P.p_es
    g_e = P.gamma_e
    exp_bsr = 1.0 - 1.0 / g_e
    exp_t = (g_e - 1.0) / g_e
    k_t = P.c_t1 * P.a_t
    c_t2, r_t = P.c_t2, P.r_t
    eta_tmmax, c_m, bsr_opt = P.eta_tmmax, P.c_m, P.bsr_opt
    k_wg = P.c_wg1 * P.a_wg
    c_wg2 = P.c_wg2
    r_e = P.r_e
    sqrt, exp, inf = math.sqrt, math.exp, math.inf

    def rhs(
        w: float,
        p_im: float,
        p_em: float,
        w_tc: float,
        pump_position: float,
        load_a: float,
        load_b: float,
        load_c: float,
        full: bool = False,
    ) -> tuple[float, float, float, float, float] | OperatingPoint:
        wg = w if w > W_FLOOR else W_FLOOR
        pim = p_im if p_im > P_FLOOR else P_FLOOR
        pem = p_em if p_em > P_FLOOR else P_FLOOR
        wtc = w_tc if w_tc > W_TC_FLOOR else W_TC_FLOOR

        # Compressor: flow from the speed line through the zero-flow line Pi_cmax.
        pi_c = pim / p_cb
        w_c = wtc / sqrt_theta
        n_c = w_c / n_norm
        pi_cmax = (w_c * w_c * k_cmax + 1.0) ** exp_cmax
        ratio = pi_c / pi_cmax
        mdot_c = (m1 * n_c * n_c + m2 * n_c + m3) * smooth_sqrt(1.0 - ratio * ratio) * flow_scale
        phi = mdot_c * k_phi / wtc
        d_phi = phi - phi_opt
        d_n = n_c - n_opt
        eta_c = eta_cmax - (q1 * d_phi * d_phi + 2.0 * q3 * d_phi * d_n + q2 * d_n * d_n)
        if eta_c < ETA_C_MIN:
            eta_c = ETA_C_MIN
        power_c = mdot_c * cpa_tcb * ((pi_c if pi_c > 1.0 else 1.0) ** exp_c - 1.0) / eta_c

        # Cylinder air, fuel and torque.
        eta_vol = c1 * sqrt(pim) + c2 * sqrt(wg) + c3
        mdot_ci = eta_vol * pim * wg * k_ci
        u_f = fuel_law(pump_position, wg)
        mdot_f = k_fuel * u_f * wg
        x = u_f / wg
        eta_ig = (a_isl * x * x + b_isl * x + isl1) * otto
        if eta_ig < 0.0:
            eta_ig = 0.0
        work = k_ig * eta_ig * u_f - v_d * 1e5 * (f1 * wg * wg + f2 * wg + f3) - v_d * (pem - pim)
        torque = work / four_pi
        load_torque = load_a + load_b * w + load_c * w * w

        # Exhaust temperature.
        mdot_e = mdot_f + mdot_ci
        q_in = mdot_f * q_lhv / mdot_e
        t_eo = eta_sc * (pem / pim) ** exp_em * rc_pow * (q_in / cp_a + t_im_rc)
        t_em = t_amb_r + (t_eo - t_amb_r) * exp(-h_v / (mdot_e * cp_e))

        # Turbine and wastegate: no flow and no power at or past Pi_t = 1.
        pi_t = p_es / pem
        u_wg = wastegate_law(pim)
        if pi_t < 1.0:
            flow_t = pem / sqrt(t_em * r_e)
            mdot_t = flow_t * k_t * smooth_sqrt(1.0 - pi_t**c_t2)
            mdot_wg = flow_t * k_wg * u_wg * smooth_sqrt(1.0 - pi_t**c_wg2)
            expansion = 1.0 - pi_t**exp_bsr
            bsr = r_t * wtc / sqrt(2.0 * cp_e * t_em * expansion)
            eta_tm = eta_tmmax - c_m * (bsr - bsr_opt) ** 2
            if eta_tm < ETA_TM_MIN:
                eta_tm = ETA_TM_MIN
            power_t = mdot_t * cp_e * t_em * eta_tm * (1.0 - pi_t**exp_t)
        else:
            mdot_t = mdot_wg = power_t = 0.0
            bsr, eta_tm = inf, ETA_TM_MIN

        dw = (torque - load_torque) / j_e
        dp_im = k_is * (mdot_c - mdot_ci)
        dp_em = k_em_r * t_em * (mdot_ci + mdot_f - mdot_t - mdot_wg) / v_em
        dw_tc = (power_t - power_c) / (wtc * j_tc)
        lam = mdot_ci / (afs * mdot_f) if mdot_f > 0.0 else inf
        if not full:
            return dw, dp_im, dp_em, dw_tc, lam
        return OperatingPoint(
            dw, dp_im, dp_em, dw_tc, u_f, u_wg, mdot_c, mdot_ci, mdot_f, mdot_t, mdot_wg, lam,
            torque, load_torque, t_em, pi_c, pi_t, eta_c, eta_tm, bsr, power_c, power_t,
        )  # fmt: skip

    return rhs


#: Typical magnitude of each state, to scale the steady-state residual and Newton steps.
_STATE_SCALE = (100.0, 1.0e5, 1.0e5, 1.0e4)


def steady_residual(rhs: Rhs, state: State, pump_position: float, load: Load) -> float:
    """Largest scaled derivative at ``state``, 1/s: zero at a steady state."""
    f = rhs(*state, pump_position, *load)
    return max(abs(f[i]) / _STATE_SCALE[i] for i in range(4))


def solve_steady_state(
    rhs: Rhs,
    pump_position: float,
    load: Load,
    guess: State,
    tol: float = 1e-10,
    max_iter: int = 40,
) -> State | None:
    """Newton's method on the four derivatives from ``guess``; ``None`` if it fails.

    Forward-difference Jacobian in scaled variables, steps halved until the residual
    falls (a guess near the stable operating point converges in a few iterations;
    the caller settles the guess by integrating first).
    """
    import numpy as np

    s = np.array(_STATE_SCALE)
    x = np.array(guess, dtype=float) / s

    def f(z: np.ndarray) -> np.ndarray:
        return np.array(rhs(*(z * s), pump_position, *load)[:4]) / s

    fx = f(x)
    for _ in range(max_iter):
        norm = float(np.max(np.abs(fx)))
        if norm < tol:
            return State(*(x * s))
        jac = np.empty((4, 4))
        for j in range(4):
            dz = 1e-7 * max(1.0, abs(x[j]))
            xp = x.copy()
            xp[j] += dz
            jac[:, j] = (f(xp) - fx) / dz
        try:
            dx = np.linalg.solve(jac, -fx)
        except np.linalg.LinAlgError:
            return None
        step = 1.0
        while step > 1e-4:
            xn = x + step * dx
            if np.all(xn > 0.0):
                fn = f(xn)
                if np.all(np.isfinite(fn)) and float(np.max(np.abs(fn))) < norm:
                    break
            step *= 0.5
        else:
            return None
        x, fx = xn, fn
    return State(*(x * s)) if float(np.max(np.abs(fx))) < tol else None
