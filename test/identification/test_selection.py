"""Structure selection tables (Figure 2) and their determinism across processes."""

from __future__ import annotations

import json

import numpy as np
import pytest

from diesel_ros.identification import IdentificationError, select_structure


def test_tables_are_well_formed_and_json_ready(first_order_data):
    u, y, _, _ = first_order_data
    candidates = [(1, [1], [1]), (2, [1], [1]), (1, [2], [1])]
    messages: list[str] = []
    sel = select_structure(
        u,
        y,
        candidates,
        4,
        [2, 4],
        max_iter=15,
        n_workers=1,
        progress=messages.append,
        name="speed",
    )
    assert len(sel.order_table) == 3 and len(sel.hidden_table) == 2
    for row in sel.order_table + sel.hidden_table:
        assert {"na", "nb", "nk", "hidden", "fpe", "mse", "n_params"} <= row.keys()
        assert row["fpe"] > 0
    best_order = min(sel.order_table, key=lambda r: r["fpe"])
    assert (sel.na, sel.nb, sel.nk) == (best_order["na"], best_order["nb"], best_order["nk"])
    assert all((r["na"], r["nb"], r["nk"]) == (sel.na, sel.nb, sel.nk) for r in sel.hidden_table)
    assert sel.hidden == min(sel.hidden_table, key=lambda r: r["fpe"])["hidden"]
    assert sel.fpe == pytest.approx(min(r["fpe"] for r in sel.hidden_table))
    doc = json.loads(json.dumps(sel.to_dict()))
    assert doc["selected"]["hidden"] == sel.hidden
    assert len(messages) == 4  # 3 orders + 1 new hidden count (4 is reused)
    assert messages[0].startswith("speed: order")


def test_two_workers_give_the_same_result_as_one(first_order_data):
    u, y, _, _ = first_order_data
    candidates = [(1, [1], [1]), (2, [1], [1])]
    one = select_structure(u, y, candidates, 3, [2, 3], max_iter=10, n_workers=1)
    two = select_structure(u, y, candidates, 3, [2, 3], max_iter=10, n_workers=2)
    assert _rows(one) == _rows(two)
    np.testing.assert_array_equal(one.model.theta_, two.model.theta_)


def _rows(sel) -> list[dict]:
    """Both tables without the timings (the only part that may differ)."""
    return [
        {k: v for k, v in r.items() if k != "seconds"} for r in sel.order_table + sel.hidden_table
    ]


@pytest.mark.parametrize(
    "candidates, hidden, match",
    [
        ([], [2], "no structure"),
        ([(1, [1], [1])], [], "no hidden"),
        ([("x", [1], [1])], [2], "structure"),
        ([(1, [1], [1])], [0], "positive"),
    ],
)
def test_bad_search_spaces_are_refused(first_order_data, candidates, hidden, match):
    u, y, _, _ = first_order_data
    with pytest.raises(IdentificationError, match=match):
        select_structure(u, y, candidates, 2, hidden, n_workers=1)


def test_bad_data_is_refused_before_any_fit():
    with pytest.raises(IdentificationError, match="NaN"):
        select_structure(np.full((50, 1), np.nan), np.zeros(50), [(1, [1], [1])], 2, [2])
