"""OBS pruning (diesel_ros.nnsysid.prune): the saliency formula, masks through LM and files."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from diesel_ros.benchmarks.nnoe import narendra_system
from diesel_ros.fitting.generic import FittedModel, load_model_dir, save_model_dir
from diesel_ros.identification import NNOE, IdentificationError, ModelFileError
from diesel_ros.nnsysid.errors import NotFittedError
from diesel_ros.nnsysid.marquardt import marquardt
from diesel_ros.nnsysid.prune import MaskedProblem, obs_prune, obs_step, retrain, saliencies


class _Linear:
    """e = y - A theta: a quadratic criterion, where OBS is exact."""

    def __init__(self, A: np.ndarray, y: np.ndarray) -> None:
        self.A, self.y = A, y

    def residuals(self, theta: np.ndarray) -> tuple[np.ndarray, Any]:
        return self.y - self.A @ theta, None

    def jacobian(self, theta: np.ndarray, cache: Any) -> np.ndarray:
        return self.A


def test_saliency_and_correction_match_brute_force_removal() -> None:
    rng = np.random.default_rng(3)
    M, p = 40, 5
    A = rng.normal(size=(M, p)) + 0.5 * rng.normal(size=(M, 1))  # correlated columns
    y = A @ rng.normal(size=p) + 0.3 * rng.normal(size=M)
    theta = np.linalg.lstsq(A, y, rcond=None)[0]
    W0 = 0.5 * float(np.sum((y - A @ theta) ** 2)) / M
    zeta, Hinv = saliencies(theta, A, np.zeros(p), ridge=0.0)
    increase = []
    for q in range(p):
        keep = [i for i in range(p) if i != q]
        sub = np.linalg.lstsq(A[:, keep], y, rcond=None)[0]
        W_q = 0.5 * float(np.sum((y - A[:, keep] @ sub) ** 2)) / M
        increase.append(W_q - W0)
        assert zeta[q] == pytest.approx(W_q - W0, rel=1e-8)
        moved = obs_step(theta, Hinv, q)
        assert moved[q] == 0.0
        np.testing.assert_allclose(moved[keep], sub, rtol=1e-8, atol=1e-12)
    assert int(np.argmin(zeta)) == int(np.argmin(increase))  # OBS removes the cheapest


def test_masked_weights_stay_zero_under_levenberg_marquardt() -> None:
    rng = np.random.default_rng(4)
    A = rng.normal(size=(30, 4))
    y = A @ np.array([1.0, -2.0, 0.5, 3.0])
    mask = np.array([True, False, True, True])
    problem = MaskedProblem(_Linear(A, y), mask)
    result = marquardt(problem, np.zeros(3), max_iter=50)
    full = problem.full(result.theta)
    assert full[1] == 0.0
    np.testing.assert_allclose(full, np.linalg.lstsq(A * mask, y, rcond=None)[0], atol=1e-6)


def _record(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    u = rng.uniform(-2.0, 2.0, n)
    return u[:, None], narendra_system(u) + 0.02 * rng.normal(size=n)


def test_pruned_weights_stay_zero_through_retraining_and_a_file(tmp_path: Path) -> None:
    u, y = _record(400, 1)
    net = NNOE(2, [2], [1], 4, restarts=1).fit(u, y, max_iter=30)
    assert net.mask_ is None
    result = obs_prune(net, [(u, y)], steps=6, retrain_iter=3)
    assert len(result.removed) == 6 == net.n_params - result.kept
    assert not net.mask_[result.removed].any() and np.all(net.theta_[result.removed] == 0.0)
    before = net.theta_.copy()
    retrain(net, [(u, y)], max_iter=20)
    assert np.all(net.theta_[result.removed] == 0.0)
    assert not np.allclose(net.theta_, before)  # the free weights did move
    model = FittedModel("nnoe", ["u"], "y", net, 0.1)
    path = save_model_dir(model, tmp_path / "m")
    loaded = load_model_dir(path).net
    np.testing.assert_array_equal(loaded.mask_, net.mask_)
    np.testing.assert_array_equal(loaded.theta_, net.theta_)
    retrain(loaded, [(u, y)], max_iter=10)
    assert np.all(loaded.theta_[result.removed] == 0.0)
    net.fit(u, y, max_iter=5)  # a new fit starts a new network: nothing removed
    assert net.mask_ is None


def test_pruning_by_heldout_keeps_the_best_step() -> None:
    u, y = _record(500, 2)
    held = _record(300, 3)
    net = NNOE(2, [2], [1], 6, restarts=1).fit(u, y, max_iter=40)
    result = obs_prune(net, [(u, y)], held=[held], retrain_iter=3)
    best = min(row["heldout_rmse"] for row in result.trace)
    kept = next(r for r in result.trace if r["weights"] == result.kept)
    assert kept["heldout_rmse"] == best and result.by == "heldout"
    assert int(net.mask_.sum()) == result.kept


def test_bad_calls_are_refused(tmp_path: Path) -> None:
    u, y = _record(200, 4)
    with pytest.raises(NotFittedError):
        obs_prune(NNOE(1, [1], [1], 2), [(u, y)])
    net = NNOE(1, [1], [1], 2, restarts=1).fit(u, y, max_iter=5)
    with pytest.raises(IdentificationError, match="stop_ratio"):
        obs_prune(net, [(u, y)], stop_ratio=0.5)
    obs_prune(net, [(u, y)], steps=1, retrain_iter=0)
    with pytest.raises(IdentificationError, match="mask"):
        net.set_weights(net.theta_, net.scaling_, ~net.mask_)  # removes non-zero weights
    with pytest.raises(IdentificationError, match="mask"):
        net.set_weights(net.theta_, net.scaling_, net.mask_[:-1])
    path = save_model_dir(FittedModel("nnoe", ["u"], "y", net, 0.1), tmp_path / "m")
    doc = json.loads((path / "model.json").read_text())
    free = int(np.flatnonzero(net.mask_)[0])
    doc["structure"]["pruned"] = [free]  # a weight that is not zero
    (path / "model.json").write_text(json.dumps(doc))
    with pytest.raises(ModelFileError, match="pruned"):
        load_model_dir(path)


def test_search_prunes_the_chosen_network_when_asked() -> None:
    from diesel_ros.nnsysid.heldout import SearchSpace, select_nnoe

    u, y = _record(600, 5)
    space = SearchSpace(orders=((2, 2),), hidden_candidates=(4,), decays=(0.0,), max_delay=1,
                        seed_restarts=1, max_iter=20, final_max_iter=20, blocks=1, prune=True,
                        prune_retrain_iter=2)
    selection = select_nnoe([(u, y)], space)
    pruning = selection.to_dict()["pruning"]
    net = selection.model
    counts = pruning["heldout_rmse_by_count"]
    assert pruning["remove"] == int(np.argmin(counts))
    assert pruning["applied"] == bool(pruning["remove"])
    if pruning["remove"]:
        assert pruning["applied"] and int((~net.mask_).sum()) == pruning["remove"]
        assert np.all(net.theta_[~net.mask_] == 0.0)
    off = select_nnoe([(u, y)], SearchSpace(**{**space.__dict__, "prune": False}))
    assert off.to_dict()["pruning"] == {"applied": False, "reason": "not asked"}
    assert off.model.mask_ is None
