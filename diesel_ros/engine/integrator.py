"""One engine sample of classical RK4, compiled: the hot loop of the virtual engine.

A sample of 0.1 s is 50 RK4 sub-steps of 2 ms (the exhaust manifold sets that step),
200 evaluations of :func:`~diesel_ros.engine.mvem.signals`. Interpreted that is about
0.4 ms a sample, as much as two DDS round trips, and the lockstep loop through DDS
would spend most of its time integrating. So this module compiles the model's own
functions with numba (``cache=True``: once per installation, then loaded in a few
tens of milliseconds) and runs the whole sample, opacimeter lag included, in one call.

Compiled and interpreted give the same bits: no fast-math, the same libm ``exp`` and
``pow``, IEEE ``sqrt`` (``test_integrator`` checks). Without numba, or with
``DIESEL_ROS_JIT=0`` (to step through the model in a debugger), the same functions run
interpreted, about ten times slower. A copy of this module executed with
``_INTERPRETED = True`` in its namespace (:class:`~diesel_ros.engine.VirtualEngine` with
``compiled=False``) runs interpreted without importing numba at all: what a realtime
engine uses, for which 0.4 ms a sample is nothing beside its period, while importing
numba and loading the cached code is over a second of its start-up.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any, TypeVar, cast

import numpy as np

from diesel_ros.engine import mvem, opacity, pump

_F = TypeVar("_F", bound=Callable[..., Any])


def _compiler() -> Callable[[_F], _F]:
    if globals().get("_INTERPRETED") or os.environ.get("DIESEL_ROS_JIT", "1") == "0":
        return lambda fn: fn
    try:
        import numba
    except ImportError:  # pragma: no cover - numba is a requirement; keep working without
        return lambda fn: fn
    # a dispatcher calls like the function it compiles; its stubs say Dispatcher[_F]
    return cast("Callable[[_F], _F]", numba.njit(cache=True))


_compile = _compiler()

_signals = _compile(mvem.signals)
_fuel = _compile(pump.fuel_per_cycle)
_wastegate = _compile(mvem.wastegate_opening)
_smoke = _compile(opacity.steady_state_opacity)
_lag = _compile(opacity.lag_step)


@_compile
def _derivatives(
    w: float, p_im: float, p_em: float, w_tc: float, pump_position: float,
    load_a: float, load_b: float, load_c: float,
    k: mvem.ModelConstants, f: pump.FuelConstants, wg_limit: float, wg_band: float,
) -> tuple[float, float, float, float, float]:  # fmt: skip
    u_f = _fuel(pump_position, w if w > mvem.W_FLOOR else mvem.W_FLOOR, f)
    u_wg = _wastegate(p_im if p_im > mvem.P_FLOOR else mvem.P_FLOOR, wg_limit, wg_band)
    s = _signals(w, p_im, p_em, w_tc, u_f, u_wg, load_a, load_b, load_c, k)
    return s[0], s[1], s[2], s[3], s[11]


@_compile
def rk4_sample(
    w: float, pi: float, pe: float, wt: float, pump_position: float,
    load_a: float, load_b: float, load_c: float,
    k: mvem.ModelConstants, f: pump.FuelConstants, wg_limit: float, wg_band: float,
    h: float, lagged: float, o: opacity.OpacityConstants, lag_out: np.ndarray,
) -> tuple[float, float, float, float]:  # fmt: skip
    """Hold the pump position for ``len(lag_out)`` sub-steps of ``h``; the new state.

    ``lag_out[i]`` receives the opacimeter's lag after sub-step ``i``, fed with the
    ``lambda`` of the first and last RK4 stages (start and predicted end of the
    sub-step, no extra evaluation), starting from ``lagged``.
    """
    h2, h6 = 0.5 * h, h / 6.0
    T, a, b, c = pump_position, load_a, load_b, load_c
    for i in range(lag_out.shape[0]):
        a1, b1, c1, d1, lam1 = _derivatives(w, pi, pe, wt, T, a, b, c, k, f, wg_limit, wg_band)
        a2, b2, c2, d2, _l = _derivatives(
            w + h2 * a1, pi + h2 * b1, pe + h2 * c1, wt + h2 * d1, T, a, b, c,
            k, f, wg_limit, wg_band,
        )  # fmt: skip
        a3, b3, c3, d3, _l = _derivatives(
            w + h2 * a2, pi + h2 * b2, pe + h2 * c2, wt + h2 * d2, T, a, b, c,
            k, f, wg_limit, wg_band,
        )  # fmt: skip
        a4, b4, c4, d4, lam4 = _derivatives(
            w + h * a3, pi + h * b3, pe + h * c3, wt + h * d3, T, a, b, c,
            k, f, wg_limit, wg_band,
        )  # fmt: skip
        w += h6 * (a1 + 2.0 * (a2 + a3) + a4)
        pi += h6 * (b1 + 2.0 * (b2 + b3) + b4)
        pe += h6 * (c1 + 2.0 * (c2 + c3) + c4)
        wt += h6 * (d1 + 2.0 * (d2 + d3) + d4)
        u0 = _smoke(lam1, o.opacity_max, o.lambda_50, o.slope)
        u1 = _smoke(lam4, o.opacity_max, o.lambda_50, o.slope)
        lagged = _lag(lagged, u0, u1, o.decay, o.ramp)
        lag_out[i] = lagged
    return w, pi, pe, wt


#: True when :func:`rk4_sample` runs compiled (numba dispatchers keep the ``py_func``).
COMPILED: bool = hasattr(rk4_sample, "py_func")

