"""The four-state mean-value engine model (MVEM) of docs/ENGINE.md.

States: engine speed ``w`` (rad/s), intake and exhaust manifold pressures ``p_im``,
``p_em`` (Pa) and turbocharger speed ``w_tc`` (rad/s). The sub-models (compressor,
cylinder air, indicated efficiency, friction and pumping, exhaust temperature, turbine,
wastegate) are the published Sivertsson-Eriksson equations; only the guards are ours.
The published code has none, and an integrator that wanders a little off the map
(a fuel cut at low speed, a compressor near its zero-flow line) must still get finite,
physically signed numbers:

- the square roots of the flow laws, ``sqrt(1 - (Pi_c/Pi_cmax)^2)`` and
  ``sqrt(1 - Pi_t^c)``, continue as straight lines near zero flow (:func:`linear_sqrt`),
  so their infinite slope there does not make the manifolds infinitely stiff for a
  fixed-step integrator; at and past zero flow (``Pi_c >= Pi_cmax``, ``Pi_t >= 1``) the
  flow is zero, never reversed;
- the compressor and turbine efficiencies are bounded below (``ETA_C_MIN``,
  ``ETA_TM_MIN``) so power never divides by a vanishing or negative efficiency;
- the compressor never absorbs negative power (``Pi_c < 1`` counts as ``Pi_c = 1``),
  the indicated efficiency never goes negative, and speeds and pressures used inside
  ratios and roots are floored at small positive values;
- a stalled engine stays stalled: the load cannot turn it backwards.

Speed uses ``dw/dt = (M - M_load) / J``, the published ``(P_ice - P_load) / (w J)`` with
``P = M w`` cancelled, so it stays regular as ``w`` goes to zero.

:func:`signals` is scalar code with :mod:`math`, written in the subset of Python that numba
compiles: the integrator (:mod:`~diesel_ros.engine.integrator`) evaluates it four times
per 2 ms sub-step, 200 times a sample, which costs about 2 us a call interpreted and a
few tens of nanoseconds compiled. Everything else (steady states, the operating point,
tests) calls the same function interpreted, so there is one copy of the equations.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple, Protocol

import numpy as np

from diesel_ros.engine.params import EngineParams

#: Lower bound of the compressor efficiency used in the power equation.
ETA_C_MIN = 0.2
#: Lower bound of the turbine-mechanical efficiency.
ETA_TM_MIN = 0.1
#: Smallest speeds and pressures used inside roots and ratios.
W_FLOOR = 1.0  # rad/s
W_TC_FLOOR = 10.0  # rad/s
P_FLOOR = 1.0e3  # Pa
#: Below these arguments the flow-law square roots continue as straight lines to zero
#: (compressor ``1 - (Pi_c/Pi_cmax)^2``; turbine and wastegate ``1 - Pi_t^c``). The
#: turbine's is larger because the exhaust manifold is the fastest state: with slope
#: ``1/sqrt(0.05)`` its mode stays inside RK4's stability limit at 2 ms down to zero
#: flow for exhaust at idle temperatures (about -1500 1/s against the limit -1390 1/s
#: at 2 ms is reached only by hot gas near zero flow, which the exhaust flow itself
#: drives away). Running engines never reach them: idle has ``1 - Pi_t^c_t2`` of 0.1.
SQRT_LINEAR_C = 0.01
SQRT_LINEAR_T = 0.05
_SLOPE_C = 1.0 / math.sqrt(SQRT_LINEAR_C)
_SLOPE_T = 1.0 / math.sqrt(SQRT_LINEAR_T)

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
    ) -> tuple[float, float, float, float, float] | OperatingPoint:
        """Evaluate at the state (``w``, ``p_im``, ``p_em``, ``w_tc``) and the inputs.

        The arguments are flat floats, the load ``M = load_a + load_b w + load_c w^2``
        as three coefficients, so that the steady-state solver and the integrator can
        splat a :class:`State` and a :data:`Load` without building objects per call.
        """


def linear_sqrt(x: float, x0: float) -> float:
    """``sqrt(x)`` for ``x >= x0``, the line ``x / sqrt(x0)`` below, 0 for ``x <= 0``.

    Continuous at ``x0`` with the finite slope ``1/sqrt(x0)`` down to zero flow, where
    ``sqrt`` has an infinite one. (:func:`signals` inlines it.)
    """
    if x >= x0:
        return math.sqrt(x)
    return x / math.sqrt(x0) if x > 0.0 else 0.0


def cylinder_air_flow(params: EngineParams, p_im: float, w: float) -> float:
    """Air into the cylinders, kg/s: ``eta_vol p_im w V_D / (4 pi R_a T_im)``."""
    p_im = max(p_im, P_FLOOR)
    w = max(w, 0.0)
    eta_vol = params.c1 * math.sqrt(p_im) + params.c2 * math.sqrt(w) + params.c3
    return eta_vol * p_im * w * params.v_d / (4.0 * math.pi * params.r_a * params.t_im)


def closed_wastegate(p_im: float) -> float:
    """The published model's wastegate: always closed."""
    return 0.0


def wastegate_opening(p_im: float, limit_pa: float, band_pa: float) -> float:
    """Our boost limiter: closed up to ``limit_pa``, fully open ``band_pa`` above it.

    A spring-loaded actuator fed with boost pressure opens in proportion to the boost
    above its cracking pressure. Without it the published model leaves its valid
    envelope (p_im, p_em, w_tc) from about T = 0.8 with u_f,max = 150 mg. An infinite
    ``limit_pa`` keeps it closed. (Compiled into the integrator, see :func:`signals`.)
    """
    opening = (p_im - limit_pa) / band_pa
    return 0.0 if opening < 0.0 else (1.0 if opening > 1.0 else opening)


def proportional_wastegate(limit_pa: float, band_pa: float) -> WastegateLaw:
    """:func:`wastegate_opening` with its limit and band bound."""

    def law(p_im: float) -> float:
        return wastegate_opening(p_im, limit_pa, band_pa)

    return law


class ModelConstants(NamedTuple):
    """The published parameters folded into the constants :func:`signals` uses.

    Folded once (:func:`model_constants`) because in a function this small every
    multiplication shows in the run time; a tuple of floats because the compiled
    integrator (:mod:`~diesel_ros.engine.integrator`) takes it as one typed argument.
    """

    k_n: float  #: compressor N = w_tc k_n (w_c / 15000, corrected speed)
    k_cmax: float  #: Pi_cmax = (w_tc^2 k_cmax + 1)^exp_cmax
    exp_cmax: float
    exp_a: float  #: (gamma_a - 1) / gamma_a
    inv_p_cb: float
    m1: float  #: compressor flow polynomial in N, scaled to the inlet state
    m2: float
    m3: float
    k_phi: float  #: flow coefficient Phi = mdot_c k_phi / w_tc
    eta_cmax: float
    phi_opt: float
    n_opt: float
    q1: float
    q2: float
    q3x2: float
    cpa_tcb: float
    c1: float  #: volumetric efficiency
    c2: float
    c3: float
    k_ci: float  #: cylinder air flow per (eta_vol p_im w)
    a_ig: float  #: indicated efficiency (a x + b) x + c, x = u_f / w
    b_ig: float
    c_ig: float
    k_ig: float  #: torque per (eta_ig u_f)
    f1: float  #: friction torque polynomial in w
    f2: float
    f3: float
    k_pump: float  #: pumping torque per (p_em - p_im)
    k_fuel: float  #: fuel mass flow per (u_f w)
    inv_je: float
    k_eo: float  #: exhaust temperature
    k_q: float
    t_im_rc: float
    t_amb_r: float
    k_h: float
    p_es: float  #: turbine and wastegate
    r_e: float
    cp_e: float
    exp_e: float  #: (gamma_e - 1) / gamma_e
    k_t: float
    c_t2: float
    k_wg: float
    c_wg2: float
    r_t: float
    k_bsr: float
    eta_tmmax: float
    c_m: float
    bsr_opt: float
    k_is: float  #: state derivatives
    k_em: float
    inv_jtc: float
    inv_afs: float


def model_constants(params: EngineParams) -> ModelConstants:
    """Fold the published parameters into :class:`ModelConstants` (rearranged, not changed)."""
    P = params
    four_pi = 4.0 * math.pi
    g_a, g_e = P.gamma_a, P.gamma_e
    theta = P.t_cb / P.t_amb  # compressor: N = w_c / 15000, w_c = w_tc / sqrt(T_cb / T_amb)
    flow_scale = (P.p_cb / P.p_amb) / math.sqrt(theta)
    otto = 1.0 - P.r_c ** (1.0 - P.gamma_cyl)
    a_isl = (P.isl2 - P.isl1) / (-(P.isl3**2))
    k_fr = P.v_d * 1e5 / four_pi
    return ModelConstants(
        k_n=1.0 / (math.sqrt(theta) * P.w_c_norm),
        k_cmax=P.r_comp**2 * P.psi_max / (2.0 * P.cp_a * P.t_cb) / theta,
        exp_cmax=g_a / (g_a - 1.0),
        exp_a=(g_a - 1.0) / g_a,  # also 1 - 1/gamma_a of the exhaust temperature
        inv_p_cb=1.0 / P.p_cb,
        m1=P.m1 * flow_scale,
        m2=P.m2 * flow_scale,
        m3=P.m3 * flow_scale,
        k_phi=P.r_a * P.t_cb / (8.0 * P.r_comp**3 * P.p_cb),
        eta_cmax=P.eta_cmax,
        phi_opt=P.phi_opt,
        n_opt=P.n_opt,
        q1=P.q1,
        q2=P.q2,
        q3x2=2.0 * P.q3,
        cpa_tcb=P.cp_a * P.t_cb,
        c1=P.c1,
        c2=P.c2,
        c3=P.c3,
        k_ci=P.v_d / (four_pi * P.r_a * P.t_im),
        a_ig=a_isl * otto,
        b_ig=-2.0 * a_isl * P.isl3 * otto,
        c_ig=P.isl1 * otto,
        k_ig=P.n_cyl * P.q_lhv * 1e-6 / four_pi,
        f1=P.f1 * k_fr,
        f2=P.f2 * k_fr,
        f3=P.f3 * k_fr,
        k_pump=P.v_d / four_pi,
        k_fuel=1e-6 * P.n_cyl / four_pi,
        inv_je=1.0 / P.j_e,
        k_eo=P.eta_sc * P.r_c ** (1.0 - g_a),
        k_q=P.q_lhv / P.cp_a,
        t_im_rc=P.t_im * P.r_c ** (g_a - 1.0),
        t_amb_r=P.t_amb_r,
        k_h=P.h_tot * P.v_tot / P.cp_e,
        p_es=P.p_es,
        r_e=P.r_e,
        cp_e=P.cp_e,
        exp_e=(g_e - 1.0) / g_e,  # = 1 - 1/gamma_e, used by both BSR and power
        k_t=P.c_t1 * P.a_t,
        c_t2=P.c_t2,
        k_wg=P.c_wg1 * P.a_wg,
        c_wg2=P.c_wg2,
        r_t=P.r_t,
        k_bsr=2.0 * P.cp_e,
        eta_tmmax=P.eta_tmmax,
        c_m=P.c_m,
        bsr_opt=P.bsr_opt,
        k_is=P.r_a * P.t_im / P.v_is,
        k_em=P.r_e / P.v_em,
        inv_jtc=1.0 / P.j_tc,
        inv_afs=1.0 / P.afs,
    )


def signals(
    w: float,
    p_im: float,
    p_em: float,
    w_tc: float,
    u_f: float,
    u_wg: float,
    load_a: float,
    load_b: float,
    load_c: float,
    k: ModelConstants,
) -> tuple[float, ...]:
    """Every signal of the model (the fields of :class:`OperatingPoint`, in order).

    The inputs are the published model's: fuel ``u_f`` (mg per cycle and cylinder, from
    the pump at the floored speed) and wastegate opening ``u_wg`` (0..1). Written in the
    subset of Python that numba compiles (scalars, ``math``, one tuple argument), so the
    integrator runs this very function compiled while everything else calls it as is.
    """
    wg = w if w > W_FLOOR else W_FLOOR
    pim = p_im if p_im > P_FLOOR else P_FLOOR
    pem = p_em if p_em > P_FLOOR else P_FLOOR
    wtc = w_tc if w_tc > W_TC_FLOOR else W_TC_FLOOR

    # Compressor: flow on the speed line, zero at the zero-flow line Pi_cmax.
    n_c = wtc * k.k_n
    pi_c = pim * k.inv_p_cb
    ratio = pi_c / (wtc * wtc * k.k_cmax + 1.0) ** k.exp_cmax
    arg = 1.0 - ratio * ratio
    # linear_sqrt, inlined here and below
    root = math.sqrt(arg) if arg >= SQRT_LINEAR_C else (arg * _SLOPE_C if arg > 0.0 else 0.0)
    mdot_c = ((k.m1 * n_c + k.m2) * n_c + k.m3) * root
    d_phi = mdot_c * k.k_phi / wtc - k.phi_opt
    d_n = n_c - k.n_opt
    eta_c = k.eta_cmax - (k.q1 * d_phi * d_phi + k.q3x2 * d_phi * d_n + k.q2 * d_n * d_n)
    if eta_c < ETA_C_MIN:
        eta_c = ETA_C_MIN
    power_c = mdot_c * k.cpa_tcb * (pi_c**k.exp_a - 1.0) / eta_c if pi_c > 1.0 else 0.0

    # Cylinder air, fuel, torque and load.
    mdot_ci = (k.c1 * math.sqrt(pim) + k.c2 * math.sqrt(wg) + k.c3) * pim * wg * k.k_ci
    mdot_f = k.k_fuel * u_f * wg
    x = u_f / wg
    eta_ig = (k.a_ig * x + k.b_ig) * x + k.c_ig
    if eta_ig < 0.0:
        eta_ig = 0.0
    torque = (
        k.k_ig * eta_ig * u_f - ((k.f1 * wg + k.f2) * wg + k.f3) - k.k_pump * (pem - pim)
    )
    load_torque = load_a + (load_b + load_c * w) * w

    # Exhaust temperature.
    mdot_e = mdot_f + mdot_ci
    t_eo = k.k_eo * (pem / pim) ** k.exp_a * (mdot_f * k.k_q / mdot_e + k.t_im_rc)
    t_em = k.t_amb_r + (t_eo - k.t_amb_r) * math.exp(-k.k_h / mdot_e)

    # Turbine and wastegate: no flow and no power at or past Pi_t = 1.
    pi_t = k.p_es / pem
    mdot_t = mdot_wg = power_t = 0.0
    bsr, eta_tm = math.inf, ETA_TM_MIN
    if pi_t < 1.0:
        flow_t = pem / math.sqrt(t_em * k.r_e)
        arg = 1.0 - pi_t**k.c_t2
        root = math.sqrt(arg) if arg >= SQRT_LINEAR_T else arg * _SLOPE_T
        mdot_t = flow_t * k.k_t * root
        if u_wg > 0.0:
            arg = 1.0 - pi_t**k.c_wg2
            root = math.sqrt(arg) if arg >= SQRT_LINEAR_T else arg * _SLOPE_T
            mdot_wg = flow_t * k.k_wg * u_wg * root
        expansion = 1.0 - pi_t**k.exp_e
        if expansion > 1e-12:
            bsr = k.r_t * wtc / math.sqrt(k.k_bsr * t_em * expansion)
            eta_tm = k.eta_tmmax - k.c_m * (bsr - k.bsr_opt) * (bsr - k.bsr_opt)
            if eta_tm < ETA_TM_MIN:
                eta_tm = ETA_TM_MIN
            power_t = mdot_t * k.cp_e * t_em * eta_tm * expansion

    dw = (torque - load_torque) * k.inv_je
    if w <= W_FLOOR and dw < 0.0:  # stalled
        dw = 0.0
    dp_im = k.k_is * (mdot_c - mdot_ci)
    dp_em = k.k_em * t_em * (mdot_e - mdot_t - mdot_wg)
    dw_tc = (power_t - power_c) * k.inv_jtc / wtc
    lam = mdot_ci * k.inv_afs / mdot_f if mdot_f > 0.0 else math.inf
    return (
        dw, dp_im, dp_em, dw_tc, u_f, u_wg, mdot_c, mdot_ci, mdot_f, mdot_t, mdot_wg, lam,
        torque, load_torque, t_em, pi_c, pi_t, eta_c, eta_tm, bsr, power_c, power_t,
    )  # fmt: skip


def build_rhs(params: EngineParams, fuel_law: FuelLaw, wastegate_law: WastegateLaw) -> Rhs:
    """The model as a function of state and pump position (see :class:`Rhs`).

    For the steady-state solver, the operating point and tests: any Python fuel and
    wastegate laws. The integrator runs the same :func:`signals` compiled instead.
    """
    k = model_constants(params)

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
        u_f = fuel_law(pump_position, w if w > W_FLOOR else W_FLOOR)
        u_wg = wastegate_law(p_im if p_im > P_FLOOR else P_FLOOR)
        s = signals(w, p_im, p_em, w_tc, u_f, u_wg, load_a, load_b, load_c, k)
        if not full:
            return s[0], s[1], s[2], s[3], s[11]
        return OperatingPoint(*s)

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
    s = np.array(_STATE_SCALE)
    x = np.array(guess, dtype=float) / s

    def f(z: np.ndarray) -> np.ndarray:
        w, p_im, p_em, w_tc = z * s
        scaled: np.ndarray = np.array(rhs(w, p_im, p_em, w_tc, pump_position, *load)[:4]) / s
        return scaled

    fx = f(x)
    for _ in range(max_iter):
        norm = float(np.max(np.abs(fx)))
        if norm < tol:
            return State(*(float(v) for v in x * s))  # plain floats: numpy scalars are slow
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
    return State(*(float(v) for v in x * s)) if float(np.max(np.abs(fx))) < tol else None
