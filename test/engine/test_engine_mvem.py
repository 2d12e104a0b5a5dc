"""The mean-value model: published equations reproduced, guards keep every signal finite."""

from __future__ import annotations

import itertools
import math

import pytest

from diesel_ros.engine import EngineParams
from diesel_ros.engine.mvem import (
    ETA_C_MIN,
    ETA_TM_MIN,
    OperatingPoint,
    build_rhs,
    closed_wastegate,
    cylinder_air_flow,
    linear_sqrt,
    proportional_wastegate,
)

PARAMS = EngineParams()
RPM = math.pi / 30.0


def _point(w: float, p_im: float, p_em: float, w_tc: float, u_f: float, **kw) -> OperatingPoint:
    rhs = build_rhs(PARAMS, lambda _t, _w: u_f, kw.get("wastegate", closed_wastegate))
    op = rhs(w, p_im, p_em, w_tc, 0.0, 0.0, 0.0, kw.get("load_c", 0.0), full=True)
    assert isinstance(op, OperatingPoint)
    return op


def test_published_steady_point_balances() -> None:
    """800 rpm, p_im 101.43 kPa, p_em 109.75 kPa, w_tc 2050.2 rad/s (docs/ENGINE.md).

    With the fuel that balances the exhaust manifold, the compressor delivers what the
    cylinders draw and the turbine drives the compressor, both to well under 1 %: the
    sub-models are the published ones.
    """
    state = (800.0 * RPM, 101.43e3, 109.75e3, 2050.2)
    lo, hi = 0.5, 60.0
    for _ in range(60):  # bisect the fuel for dp_em = 0
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if _point(*state, mid).dp_em > 0.0 else (mid, hi)
    op = _point(*state, lo)
    assert op.mdot_c == pytest.approx(op.mdot_ci, rel=5e-3)
    assert op.power_t == pytest.approx(op.power_c, rel=1e-2)
    assert op.u_wg == 0.0 and op.mdot_wg == 0.0


def test_derivatives_and_signals_agree() -> None:
    rhs = build_rhs(PARAMS, lambda t, _w: 150.0 * t, closed_wastegate)
    args = (150.0, 150e3, 160e3, 7000.0, 0.4, 10.0, 0.1, 0.0175)
    fast = rhs(*args)
    full = rhs(*args, full=True)
    assert fast == (full.dw, full.dp_im, full.dp_em, full.dw_tc, full.lambda_)
    assert full.u_f == pytest.approx(60.0)
    assert full.mdot_ci == pytest.approx(cylinder_air_flow(PARAMS, 150e3, 150.0))
    assert full.lambda_ == pytest.approx(full.mdot_ci / (PARAMS.afs * full.mdot_f))
    assert full.load_torque == pytest.approx(10.0 + 0.1 * 150.0 + 0.0175 * 150.0**2)
    assert full.dw == pytest.approx((full.torque - full.load_torque) / PARAMS.j_e)


@pytest.mark.parametrize(
    ("w", "p_im", "p_em", "w_tc", "u_f"),
    list(
        itertools.product(
            (0.0, 0.5, 80.0, 300.0),  # stalled .. overspeed, rad/s
            (0.0, 50e3, 200e3, 600e3),  # including beyond the zero-flow line
            (0.0, 90e3, 105.87e3, 300e3, 800e3),  # below, at and above p_es
            (0.0, 100.0, 20000.0),
            (0.0, 250.0),
        )
    ),
)
def test_every_signal_is_finite_off_the_map(
    w: float, p_im: float, p_em: float, w_tc: float, u_f: float
) -> None:
    op = _point(w, p_im, p_em, w_tc, u_f, wastegate=proportional_wastegate(300e3, 30e3))
    for name, value in op._asdict().items():
        if name in ("lambda_", "bsr") and value == math.inf:
            continue  # no fuel / no expansion: infinite by definition
        assert math.isfinite(value), name
    assert op.mdot_c >= 0.0 and op.mdot_t >= 0.0 and op.mdot_wg >= 0.0
    assert op.eta_c >= ETA_C_MIN and op.eta_tm >= ETA_TM_MIN
    assert op.power_c >= 0.0 and op.power_t >= 0.0


def test_no_turbine_flow_at_or_past_unit_pressure_ratio() -> None:
    for p_em in (PARAMS.p_es, 0.9 * PARAMS.p_es):
        op = _point(100.0, 120e3, p_em, 5000.0, 30.0, wastegate=lambda _p: 1.0)
        assert op.mdot_t == 0.0 and op.mdot_wg == 0.0 and op.power_t == 0.0


def test_no_compressor_flow_at_or_past_the_zero_flow_line() -> None:
    op = _point(100.0, 120e3, 130e3, 1000.0, 30.0)  # Pi_c far above Pi_cmax at 1000 rad/s
    assert op.mdot_c == 0.0 and op.power_c == 0.0
    assert op.dp_im < 0.0  # the cylinders empty the manifold


def test_stalled_engine_is_not_driven_backwards() -> None:
    op = _point(0.5, 100e3, 110e3, 1000.0, 0.0, load_c=1.0)
    assert op.dw == 0.0


def test_linear_sqrt_is_continuous_and_bounded() -> None:
    x0 = 0.05
    assert linear_sqrt(x0, x0) == pytest.approx(math.sqrt(x0))
    assert linear_sqrt(x0 * (1 - 1e-12), x0) == pytest.approx(math.sqrt(x0))
    assert linear_sqrt(0.0, x0) == 0.0 and linear_sqrt(-1.0, x0) == 0.0
    assert linear_sqrt(0.5, x0) == math.sqrt(0.5)
    # finite slope at zero flow, where sqrt's is infinite
    assert linear_sqrt(1e-9, x0) / 1e-9 == pytest.approx(1.0 / math.sqrt(x0))


def test_proportional_wastegate() -> None:
    law = proportional_wastegate(300e3, 30e3)
    assert law(250e3) == 0.0 and law(300e3) == 0.0
    assert law(315e3) == pytest.approx(0.5)
    assert law(330e3) == 1.0 and law(400e3) == 1.0
    assert closed_wastegate(1e6) == 0.0
