"""nmpc_fronts' comparison of two routes' records: relative changes and differing runs."""

from __future__ import annotations

import pytest

from diesel_ros.benchmarks.nmpc_fronts import against


def _run(seed: int, rmse: float, excess: float) -> dict[str, object]:
    return {"plant": "physics", "value": 0.3, "seed": seed, "profile": "fig11",
            "speed_rmse_transient": rmse, "opacity_excess": excess}


def _route(solver: str, runs: list[dict[str, object]], rmse: float,
           excess: float) -> dict[str, object]:
    return {"solver": solver, "runs": runs,
            "points": {"physics w0.3": {"speed_rmse_transient": rmse,
                                        "opacity_excess": excess}}}


def test_changes_are_relative_to_the_reference_and_small_moves_do_not_count():
    ref = _route("ipopt", [_run(0, 100.0, 2.0), _run(1, 120.0, 3.0)], 110.0, 2.5)
    # seed 0 moves by solver tolerance only (1e-5 relative), seed 1 takes another plan
    new = _route("sqp", [_run(0, 100.001, 2.0), _run(1, 118.0, 3.3)], 109.0, 2.65)
    out = against(new, ref)
    change = out["change"]["physics w0.3"]
    assert change["speed_rmse_transient"] == pytest.approx(-1.0 / 110.0)
    assert change["opacity_excess"] == pytest.approx(0.06)
    assert out["max_abs_change"] == pytest.approx(0.06)
    assert out["runs_differing"] == 1 and out["differing"][0][2] == 1
    assert out["reference"] == "ipopt"
