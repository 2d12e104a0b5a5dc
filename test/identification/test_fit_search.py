"""The budgeted held-out search: what it tries, skips, abandons and restarts."""

from __future__ import annotations

import json
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from diesel_ros.benchmarks.fit_search import narendra_data
from diesel_ros.fitting.dataset import Experiment
from diesel_ros.fitting.generic import fit_model
from diesel_ros.nnsysid import IdentificationError, SearchSpace, select_nnoe

#: A small grid that still has a clear winner on the Narendra system. budget=None pinned:
#: the tests that judge the choice must not depend on the wall clock (a budgeted search
#: does, by design); the budget tests set one explicitly.
GRID = SearchSpace(orders=((1, 1), (2, 2)), hidden_candidates=(2, 6), decays=(0.0, 1e-2),
                   max_iter=40, final_max_iter=40, max_delay=3, seed_restarts=2, budget=None)


def _record(n: int = 600, seed: int = 1) -> list[tuple[np.ndarray, np.ndarray]]:
    u, y, _ = narendra_data(n, seed)
    return [(u, y)]


def test_a_tiny_budget_tries_one_candidate_and_lists_the_rest() -> None:
    """The first candidate always runs (without it there is no model); with the budget
    spent after it, every other candidate is skipped, each with its reason, and the
    report's tried and skipped add up to the whole unbudgeted search."""
    full = select_nnoe(_record(), GRID)
    tiny = select_nnoe(_record(), replace(GRID, budget=1e-3))
    report = tiny.to_dict()
    assert report["tried"] == 1 and len(tiny.skipped) >= 3
    assert all(s["reason"].startswith("budget") for s in tiny.skipped)
    assert tiny.model.n_params == min(r["n_params"] for r in full.table)
    assert report["budget"] == 1e-3
    assert {s["stage"] for s in tiny.skipped} >= {"structure", "restart"}


def test_the_budget_bounds_the_wall_time_loosely() -> None:
    """A 3 s budget on a search that takes longer unbudgeted: it ends well within twice
    the budget (a loose bound: the machine may be busy), having skipped something."""
    space = replace(SearchSpace(seed_restarts=3), budget=3.0)
    u, y, _ = narendra_data(1500, 3)
    started = time.perf_counter()
    sel = select_nnoe([(u, y)], space)
    elapsed = time.perf_counter() - started
    assert elapsed < 2 * 3.0 + 1.0, elapsed
    assert sel.skipped, "the default search of 1500 samples took under 3 s: test is moot"
    assert np.isfinite(sel.heldout_rmse)


def test_clearly_worse_candidates_are_abandoned_after_their_first_fold() -> None:
    """Three records, three folds: a static network (na = 0) of a dynamic system is
    clearly worse than the first candidate after one fold and is not trained on the
    other two; it is never the pick."""
    segs = [_record(300, s)[0] for s in (1, 2, 3)]
    space = replace(GRID, orders=((2, 2), (0, 1)), hidden_candidates=(4, 12),
                    decays=(0.0,), seed_restarts=1, nk=1)
    sel = select_nnoe(segs, space)
    static = [r for r in sel.table if r["na"] == 0 and r["hidden"] == 12]
    assert static and static[0]["abandoned"] and len(static[0]["fold_rmse"]) == 1
    assert sel.model.na == 2
    assert len(sel.fold_rmse) == 3


def test_an_unbudgeted_search_does_not_depend_on_the_clock(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """With budget=None the same data give the same choice and the same held-out table
    however slow the machine: here every clock reading is 100 s after the last."""
    fast = select_nnoe(_record(), GRID)
    now = [0.0]

    def slow_clock() -> float:
        now[0] += 100.0
        return now[0]

    monkeypatch.setattr(time, "perf_counter", slow_clock)
    slow = select_nnoe(_record(), GRID)
    assert slow.model.structure() == fast.model.structure()
    assert np.array_equal(slow.model.theta_, fast.model.theta_)
    assert [r["heldout_rmse"] for r in slow.table] == [r["heldout_rmse"] for r in fast.table]
    assert not slow.skipped


def test_the_chosen_structure_keeps_its_best_seed_on_held_out_data() -> None:
    """The chosen structure is tried with further seeds; the lowest held-out RMSE wins."""
    sel = select_nnoe(_record(), replace(GRID, seed_restarts=3))
    restarts = [r for r in sel.table if r["stage"] == "restart"]
    assert {r["seed"] for r in restarts} == {1, 2}
    assert all((r["na"], r["hidden"]) == (sel.model.na, sel.model.hidden) for r in restarts)
    assert sel.heldout_rmse <= min(r["heldout_rmse"] for r in restarts)
    if sel.model.seed != 0:
        assert any(r["seed"] == sel.model.seed and r["heldout_rmse"] == sel.heldout_rmse
                   for r in restarts)


def test_auto_skips_the_deep_model_when_the_budget_is_spent() -> None:
    """No torch needed: with 1 s of budget the deep model is never started."""
    u, y, _ = narendra_data(400, 1)
    model = fit_model([Experiment("n", u, y)], ["u"], "y", "auto", replace(GRID, budget=1.0))
    assert model.kind == "nnoe"
    assert model.report["auto_skipped"] and "deep" in model.report["auto_skipped"][0]
    assert set(model.report["auto"]) == {"nnoe"}


def test_bad_search_settings_are_refused() -> None:
    for change, message in (({"budget": 0.0}, "budget must be a positive"),
                            ({"budget": float("nan")}, "budget must be a positive"),
                            ({"seed_restarts": 0}, "seed_restarts"),
                            ({"abandon": 1.0}, "abandon"),
                            ({"decays": ()}, "must not be empty")):
        with pytest.raises(IdentificationError, match=message):
            select_nnoe(_record(100), replace(GRID, **change))


def test_cli_budget_summary_and_bad_budget(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``--budget`` reaches the search; the JSON summary says what was tried and skipped."""
    from diesel_ros.cli import main

    u, y, _ = narendra_data(300, 1)
    path = tmp_path / "d.csv"
    np.savetxt(path, np.column_stack([u[:, 0], y]), delimiter=",", header="u,y", comments="")
    args = ["fit", str(path), "--inputs", "u", "--output", "y", "--out", str(tmp_path / "m"),
            "--max-iter", "10", "--quiet"]
    # 0.05 s: less than the 25 candidates take, however fast the fits (at 0.5 s all of
    # them ran once the fits were compiled, and nothing was left to skip)
    assert main([*args, "--budget", "0.05"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["budget"] == 0.05 and summary["tried"] >= 1 and summary["skipped"]
    assert set(summary["structure"]) == {"na", "nb", "nk", "hidden", "weight_decay", "seed"}
    report = json.loads((tmp_path / "m" / "model.json").read_text())["report"]
    assert report["budget_seconds"] == 0.05 and len(report["skipped"]) == len(summary["skipped"])
    for bad in ("0", "-3", "nan", "inf"):
        assert main([*args, "--budget", bad]) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("error: --budget must be a positive number"), err


def test_the_bouc_wen_records_are_reproducible_and_noisy_at_the_stated_level() -> None:
    """The benchmark's fourth system: same seed, same record; another seed, a fresh one;
    the output noise is 1 % of the output's standard deviation."""
    from diesel_ros.benchmarks.fit_search import bouc_wen_data

    u, y, clean = bouc_wen_data(400, 1)
    u2, _, _ = bouc_wen_data(400, 1)
    u3, _, _ = bouc_wen_data(400, 2)
    assert u.shape == (400, 1) and y.shape == clean.shape == (400,)
    assert np.array_equal(u, u2) and not np.allclose(u, u3)
    assert np.all(np.isfinite(clean)) and np.std(clean) > 0
    ratio = np.std(y - clean) / np.std(clean)
    assert 0.005 < ratio < 0.02, ratio


@pytest.mark.parametrize("name", ["ph", "cstr", "dead_zone_backlash"])
def test_the_new_systems_records_are_reproducible_and_noisy_at_the_stated_level(
        name: str) -> None:
    """The systems added after every change to the search: each record is N x 1 input and
    N outputs, the same seed gives the same record bit for bit, another seed a fresh one,
    and the output noise is 1 % of the output's standard deviation."""
    from diesel_ros.benchmarks.fit_search import SYSTEMS

    build = SYSTEMS[name][0]
    u, y, clean = build(300, 1)
    u2, y2, clean2 = build(300, 1)
    u3, _, clean3 = build(300, 2)
    assert u.shape == (300, 1) and y.shape == clean.shape == (300,)
    assert np.array_equal(u, u2) and np.array_equal(y, y2) and np.array_equal(clean, clean2)
    assert not np.allclose(u, u3) and not np.allclose(clean, clean3)
    assert np.all(np.isfinite(clean)) and np.std(clean) > 0
    ratio = np.std(y - clean) / np.std(clean)
    assert 0.005 < ratio < 0.02, ratio


def test_the_new_systems_stay_in_their_stated_operating_ranges() -> None:
    """What their docstrings claim of the records: the pH between its flat ends, the
    reactor's concentration short of the extinction at 0.96 mol/l, and a backlash that
    holds the output still on a good part of the record (0.4 of the samples here)."""
    from diesel_ros.benchmarks.fit_search import cstr_data, dead_zone_backlash_data, ph_data

    _, _, ph = ph_data(1000, 1)
    assert 4.5 < ph.min() < 6.0 and 9.5 < ph.max() < 10.5, (ph.min(), ph.max())
    u, _, ca = cstr_data(600, 1)
    assert u.min() >= 92.0 and u.max() <= 110.0 and ca.min() > 0.05 and ca.max() < 0.2
    _, _, out = dead_zone_backlash_data(1000, 1)
    held = float(np.mean(np.diff(out) == 0.0))  # a linear output never repeats exactly
    assert 0.2 < held < 0.8 and np.ptp(out) > 2.0, (held, np.ptp(out))
