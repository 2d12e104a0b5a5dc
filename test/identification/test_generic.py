"""Generic fits: several experiments, held-out selection against FPE, model files."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from ident_synthetic import aprbs_like, known_nnoe

from diesel_ros.benchmarks.nnoe import narendra_system
from diesel_ros.fitting.dataset import Experiment
from diesel_ros.fitting.generic import fit_model, load_model_dir, save_model_dir
from diesel_ros.identification import NNOE, IdentificationError, ModelFileError
from diesel_ros.nnsysid.heldout import SearchSpace, select_nnoe
from diesel_ros.nnsysid.segments import make_folds, training_problems

UNIT = {"u_mean": np.zeros(1), "u_std": np.ones(1), "y_mean": np.array(0.0),
        "y_std": np.array(1.0)}
# budget=None pinned: a budgeted search depends on the wall clock by design, and these
# tests judge what the search chooses, which must not depend on the machine's load.
SMALL = SearchSpace(orders=((1, 1), (2, 1)), hidden_candidates=(2, 3), hidden_for_order=3,
                    decays=(0.0, 1e-2), max_iter=30, final_max_iter=30, max_delay=3,
                    budget=None)


def test_no_regressor_reaches_across_experiments() -> None:
    """Each record starts from its own first output: the true weights leave no residual.

    Glued into one record, the second one's start is simulated from the end of the first,
    and the true weights no longer fit it.
    """
    net = known_nnoe()
    u_a, u_b = aprbs_like(200, seed=1), aprbs_like(150, seed=2)
    y_a = net.simulate(u_a, [0.0])
    y_b = net.simulate(u_b, [2.5])  # far from where record a ends
    oe, _ = training_problems([(u_a, y_a), (u_b, y_b)], UNIT, net.na, net.nb, net.nk, net.hidden)
    e, _ = oe.residuals(net.theta_)
    assert e.size == 199 + 149
    assert float(np.max(np.abs(e))) < 1e-12
    glued, _ = training_problems([(np.vstack([u_a, u_b]), np.concatenate([y_a, y_b]))], UNIT,
                                 net.na, net.nb, net.nk, net.hidden)
    assert float(np.max(np.abs(glued.residuals(net.theta_)[0]))) > 0.1


def test_fit_over_experiments_recovers_the_system() -> None:
    net = known_nnoe()
    segs = []
    for seed, y0 in ((1, 0.0), (2, 2.5), (3, -2.0)):
        u = aprbs_like(250, seed=seed)
        segs.append((u, net.simulate(u, [y0])))
    model = NNOE(1, [1], [1], 3, restarts=2).fit_segments(segs, max_iter=100)
    assert model.n_samples_ == 3 * 249
    u_t = aprbs_like(400, seed=9)
    y_t = net.simulate(u_t, [0.0])
    assert np.sqrt(np.mean((model.simulate(u_t, y_t[:1]) - y_t) ** 2)) < 0.02 * y_t.std()


def test_folds_tail_of_one_record_or_over_records() -> None:
    u, y = np.zeros((100, 1)), np.arange(100.0)
    (fold,) = make_folds([(u, y)], tail=0.25)
    assert fold.train[0][1][-1] == 74 and fold.held[0][1][0] == 75
    folds = make_folds([(u, y), (u, y + 1), (u, y + 2)])
    assert [len(f.held) for f in folds] == [1, 1, 1]
    assert [f.held[0][1][0] for f in folds] == [0, 1, 2]
    assert all(len(f.train) == 2 for f in folds)


def _narendra(n: int, seed: int, noise: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    u = rng.uniform(-2.0, 2.0, n)
    y = narendra_system(u)
    return u[:, None], y + noise * rng.normal(size=n), y


def _test_rmse(model: NNOE, u: np.ndarray, y: np.ndarray) -> float:
    return float(np.sqrt(np.mean((model.simulate(u, y[: model.max_lag]) - y)[12:] ** 2)))


def test_heldout_selection_beats_fpe_on_a_short_noisy_record() -> None:
    """300 noisy samples of the Narendra system, 6 noise seeds: FPE prefers the big
    network (na = nb = 3, 10 units) on every seed, and it overfits: its noise-free test
    error is 1.3 times or more the small candidate's. Selection by held-out free-run
    error among the same orders and hidden counts ends at least 10 % below FPE's pick on
    5 of the 6 seeds (measured: 0.62 0.50 0.99 0.73 0.59 0.42 of it), 35 % on average."""
    space = SearchSpace(orders=((2, 2), (3, 3)), hidden_candidates=(4, 10),
                        decays=(0.0, 1e-2), max_iter=100, final_max_iter=100, nk=1,
                        budget=None)  # the choice is judged: no wall-clock dependence
    ratios = [_compare_on_seed(space, seed) for seed in range(6)]
    assert sum(r < 0.9 for r in ratios) >= 5, ratios
    assert float(np.mean(ratios)) < 0.75, ratios


def _compare_on_seed(space: SearchSpace, seed: int) -> float:
    """Test RMSE of the held-out choice over FPE's choice, for one noise seed."""
    u, y, _ = _narendra(300, seed, 0.3)
    u_t, _, y_t = _narendra(2000, 100 + seed, 0.0)
    small = NNOE(2, [2], [1], 4, restarts=1).fit(u, y, max_iter=100)
    big = NNOE(3, [3], [1], 10, restarts=1).fit(u, y, max_iter=100)
    assert big.fpe_ < small.fpe_  # FPE picks the big one
    assert _test_rmse(big, u_t, y_t) > 1.3 * _test_rmse(small, u_t, y_t)
    chosen = select_nnoe([(u, y)], space).model
    assert chosen.n_params < big.n_params
    return _test_rmse(chosen, u_t, y_t) / _test_rmse(big, u_t, y_t)


def _experiments(n: int = 300) -> list[Experiment]:
    net = known_nnoe()
    out = []
    for seed in (1, 2):
        u = aprbs_like(n, seed=seed) * 2.0 + 5.0
        out.append(Experiment(f"e{seed}", u, net.simulate(u - 5.0, [0.0]) * 10 + 100))
    return out


def test_nnoe_model_file_round_trip(tmp_path: Path) -> None:
    model = fit_model(_experiments(), ["u"], "y", "nnoe", SMALL)
    assert model.report["candidates"] and model.report["fpe"] > 0
    save_model_dir(model, tmp_path / "m")
    loaded = load_model_dir(tmp_path / "m")
    u, y = _experiments(120)[0].u, _experiments(120)[0].y
    np.testing.assert_allclose(loaded.simulate(u, y), model.simulate(u, y), atol=1e-9)
    assert (loaded.kind, loaded.inputs, loaded.output) == ("nnoe", ["u"], "y")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m"]


def test_deep_model_file_round_trip(tmp_path: Path) -> None:
    pytest.importorskip("torch")
    from diesel_ros.fitting.deep import DeepSettings

    settings = DeepSettings(n_lag=3, nx=3, hidden=8, horizon=20, batch=16, max_steps=40,
                            eval_every=20)
    model = fit_model(_experiments(), ["u"], "y", "deep", SMALL, settings)
    assert model.kind == "deep" and np.isfinite(model.heldout_rmse)
    save_model_dir(model, tmp_path / "m")
    loaded = load_model_dir(tmp_path / "m")
    u, y = _experiments(120)[0].u, _experiments(120)[0].y
    np.testing.assert_allclose(loaded.simulate(u, y), model.simulate(u, y), atol=1e-5)
    assert loaded.simulate(u).shape == (120,)


def test_auto_keeps_the_better_held_out_model() -> None:
    pytest.importorskip("torch")
    from diesel_ros.fitting.deep import DeepSettings

    settings = DeepSettings(n_lag=3, nx=3, hidden=8, horizon=20, batch=16, max_steps=20,
                            eval_every=20)
    model = fit_model(_experiments(), ["u"], "y", "auto", SMALL, settings)
    scores = model.report["auto"]
    assert set(scores) == {"nnoe", "deep"}
    assert model.kind == min(scores, key=lambda k: scores[k]["heldout_rmse"])


def test_bad_data_is_refused() -> None:
    exps = _experiments()
    const = [replace(e, u=np.ones_like(e.u)) for e in exps]
    with pytest.raises(IdentificationError, match="input 1 is constant"):
        fit_model(const, ["u"], "y", "nnoe", SMALL)
    with pytest.raises(IdentificationError, match="output is constant"):
        fit_model([replace(e, y=np.zeros_like(e.y)) for e in exps], ["u"], "y", "nnoe", SMALL)
    short = [replace(e, u=e.u[:6], y=e.y[:6]) for e in exps]
    with pytest.raises(IdentificationError, match=r"too little data: \d+ residuals for 9 par"):
        fit_model(short, ["u"], "y", "nnoe", SMALL)
    with pytest.raises(IdentificationError, match="kind must be one of"):
        fit_model(exps, ["u"], "y", "lstm", SMALL)


def test_foreign_or_versioned_model_directories_are_refused(tmp_path: Path) -> None:
    model = fit_model(_experiments(), ["u"], "y", "nnoe", replace(SMALL, na=1, nb=1, nk=1,
                                                                      hidden=2, decays=(0.0,)))
    path = save_model_dir(model, tmp_path / "m")
    doc = json.loads((path / "model.json").read_text())
    for change, message in (({"format_version": 2}, "format version 2"),
                            ({"format": "diesel_ros.model"}, "not a diesel_ros.generic_model"),
                            ({"kind": "lstm"}, "unknown model kind 'lstm'")):
        (path / "model.json").write_text(json.dumps({**doc, **change}))
        with pytest.raises(ModelFileError, match=message):
            load_model_dir(path)
    with pytest.raises(ModelFileError, match="directory not found"):
        load_model_dir(tmp_path / "absent")


def test_nnoe_fits_never_load_torch() -> None:
    """torch is for --kind deep/auto only: nodes and NNOE fits must not pay for it."""
    import os
    import subprocess
    import sys

    code = (
        "import sys, numpy as np\n"
        "import diesel_ros.identification as ident, diesel_ros.cli.fit, diesel_ros.nodes.engine\n"
        "u = np.random.default_rng(0).uniform(-1, 1, (200, 1)); y = np.cumsum(u[:, 0]) * 0.1\n"
        "e = ident.Experiment('x', u, np.tanh(y))\n"
        "s = ident.SearchSpace(na=1, nb=1, nk=1, hidden=2, decays=(0.0,), max_iter=5)\n"
        "ident.fit_model([e], ['u'], 'y', 'nnoe', s)\n"
        "assert 'torch' not in sys.modules, 'torch was imported'\n"
    )
    root = Path(__file__).resolve().parents[2]
    env = {**os.environ, "PYTHONPATH": str(root)}
    done = subprocess.run([sys.executable, "-c", code], cwd=root, capture_output=True,
                          text=True, timeout=120, env=env)
    assert done.returncode == 0, done.stderr


def test_a_model_replaces_a_model_never_other_files(tmp_path: Path) -> None:
    model = fit_model(_experiments(), ["u"], "y", "nnoe", replace(SMALL, na=1, nb=1, nk=1,
                                                                      hidden=2, decays=(0.0,)))
    path = save_model_dir(model, tmp_path / "m")
    (path / "stale.txt").write_text("from the model before")
    save_model_dir(model, path)  # a model directory: replaced whole
    assert not (path / "stale.txt").exists() and (path / "model.json").exists()
    foreign = tmp_path / "notes"
    foreign.mkdir()
    (foreign / "mine.txt").write_text("keep me")
    with pytest.raises(IdentificationError, match="not a model directory: not replaced"):
        save_model_dir(model, foreign)
    assert [p.name for p in foreign.iterdir()] == ["mine.txt"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m", "notes"]  # no staging left
