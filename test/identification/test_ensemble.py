"""The final network as the mean of its starts, and the delay by one-step prediction."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from diesel_ros.benchmarks.fit_search import duffing_data, narendra_data
from diesel_ros.fitting.dataset import Experiment
from diesel_ros.fitting.generic import fit_model, load_model_dir, save_model_dir
from diesel_ros.nnsysid import NNOE, IdentificationError, SearchSpace, select_nnoe
from diesel_ros.nnsysid.ensemble import merge_starts, merge_weights
from diesel_ros.nnsysid.heldout import _delays, max_candidate_lag, search_folds


def _fitted(restarts: int = 4) -> tuple[NNOE, list[tuple[np.ndarray, np.ndarray]]]:
    u, y, _ = narendra_data(400, 1)
    segments = [(u, y)]
    return NNOE(2, [2], [1], 3, restarts=restarts).fit_segments(segments, 30), segments


def test_the_merged_network_computes_the_mean_of_its_starts() -> None:
    """One step of the merged network is the mean of the starts' steps, for any regressor
    (it is their hidden units side by side), and every start ran to the end."""
    net, _ = _fitted()
    assert len(net.start_weights_) == len(net.start_criteria_) == 4
    assert any(np.array_equal(t, net.theta_) for t in net.start_weights_)
    members = []
    for theta in net.start_weights_:
        m = NNOE(2, [2], [1], 3)
        m.set_weights(theta, net.scaling_)
        members.append(m)
    merged = NNOE(2, [2], [1], 12)
    merged.set_weights(merge_weights(net.start_weights_, net.n_regressors, 3), net.scaling_)
    rng = np.random.default_rng(0)
    for phi in rng.normal(size=(5, net.n_regressors)) * 2.0:
        expected = np.mean([m.predict_step(phi) for m in members])
        assert merged.predict_step(phi) == pytest.approx(expected, rel=1e-12, abs=1e-12)
    spread = np.ptp([m.predict_step(phi) for m in members])
    assert spread > 1e-6  # different minima: the test would pass for copies of one start


def test_starts_of_clearly_higher_criterion_are_left_out() -> None:
    """Only the starts within the tolerance of the lowest criterion are averaged; with one
    left the fitted network itself comes back."""
    net, segments = _fitted()
    crit = np.asarray(net.start_criteria_)
    best = float(crit.min())
    net.start_criteria_ = [best, best * 1.05, best * 1.5, best * 1.09]
    merged = merge_starts(net, segments, 0.1)
    assert merged.merged_starts_ == 3 and merged.hidden == 9
    assert merged.mse_ > 0 and np.isfinite(merged.fpe_)
    assert merge_starts(net, segments, 0.01) is net and net.merged_starts_ == 1


def test_the_search_delivers_the_merged_network_and_says_so() -> None:
    """Default search settings (final_ensemble 0.1): the final network's hidden units are
    the chosen count times the starts averaged, the report says how many; with 0 it is
    one start, as before."""
    u, y, _ = narendra_data(500, 2)
    space = SearchSpace(orders=((2, 2),), hidden_candidates=(3,), decays=(0.0,),
                        max_iter=30, final_max_iter=30, nk=1, seed_restarts=1,
                        final_restarts=4, budget=None)
    sel = select_nnoe([(u, y)], space)
    starts = sel.to_dict()["merged_starts"]
    assert 1 <= starts <= 4 and sel.model.hidden == 3 * starts
    plain = select_nnoe([(u, y)], replace(space, final_ensemble=0.0))
    assert plain.model.hidden == 3 and plain.to_dict()["merged_starts"] == 1
    with pytest.raises(IdentificationError, match="final_ensemble"):
        select_nnoe([(u, y)], replace(space, final_ensemble=-1.0))


def test_the_delay_is_ranked_by_one_step_prediction() -> None:
    """The benchmark's Duffing oscillator acts one sample after its input. The linear
    models' free runs rank delays 0, 1, 2 within 1 % of each other (the smallest, 0, is
    taken); their one-step errors give 1 (measured: 0.104, 0.099, 0.107)."""
    u, y, _ = duffing_data(2000, 1)
    space = SearchSpace()
    folds = search_folds([(u, y)], space)
    skip = max_candidate_lag(space, 1)
    assert _delays(folds, space, 1, skip)[0] == (1,)
    assert _delays(folds, replace(space, delay_criterion="simulation"), 1, skip)[0] == (0,)
    with pytest.raises(IdentificationError, match="delay_criterion"):
        select_nnoe([(u, y)], replace(space, delay_criterion="guess"))


def test_a_fixed_delay_stays_fixed_beyond_the_grid() -> None:
    """``nk`` given: the steps beyond the grid never try another delay."""
    u, y, _ = narendra_data(2400, 3)
    space = SearchSpace(orders=((1, 1), (2, 2)), hidden_candidates=(2, 4), decays=(0.0,),
                        max_iter=20, final_max_iter=20, nk=2, seed_restarts=1, budget=None)
    sel = select_nnoe([(u, y)], space)
    assert any(r["stage"] == "extend" for r in sel.table), "no step beyond the grid: moot"
    assert all(tuple(r["nk"]) == (2,) for r in sel.table) and list(sel.model.nk) == [2]


def test_a_merged_model_file_reloads_to_the_same_free_run(tmp_path: Path) -> None:
    """The mean of the starts is an ordinary NNOE in the model file: reloaded, it
    simulates the same bits, and the report says how many starts it averages."""
    u, y, _ = narendra_data(500, 4)
    space = SearchSpace(orders=((2, 2),), hidden_candidates=(3,), decays=(0.0,),
                        max_iter=30, final_max_iter=30, nk=1, seed_restarts=1,
                        final_restarts=4, final_ensemble=1.0, budget=None)
    model = fit_model([Experiment("n", u, y)], ["u"], "y", "nnoe", space)
    assert model.report["merged_starts"] == 4 and model.net.hidden == 12
    again = load_model_dir(save_model_dir(model, tmp_path / "m"))
    assert again.report["merged_starts"] == 4
    assert np.array_equal(again.simulate(u, y), model.simulate(u, y))
