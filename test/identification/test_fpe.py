"""FPE (with and without weight decay) and its use to pick a model order."""

from __future__ import annotations

import numpy as np
import pytest
from ident_synthetic import aprbs_like

from diesel_ros.identification import NNOE, fpe, select_structure
from diesel_ros.nnsysid.fpe import effective_parameters


def test_fpe_without_decay_is_akaikes():
    assert fpe(2.0, 100, 10) == pytest.approx(2.0 * 110 / 90)
    assert fpe(1.0, 10, 10) == float("inf")


def test_effective_parameters_reduce_to_p_and_shrink_with_decay():
    J = np.random.default_rng(0).normal(size=(200, 8))
    assert effective_parameters(J, 0.0) == (8.0, 8.0)
    g1, g2 = effective_parameters(J, 1e-12)
    assert g1 == pytest.approx(8.0, rel=1e-6) and g2 == pytest.approx(8.0, rel=1e-6)
    g1, g2 = effective_parameters(J, 50.0)
    assert 0 < g1 < g2 < 8.0
    assert fpe(1.0, 200, 8, gamma=(g1, g2)) < fpe(1.0, 200, 8)


def test_weight_decay_gives_an_effective_parameter_count(first_order_data):
    u, y, _, _ = first_order_data
    m = NNOE(1, [1], [1], 5, weight_decay=1.0, restarts=1).fit(u, y, max_iter=50)
    assert 0 < m.p_eff_ < m.n_params
    plain = NNOE(1, [1], [1], 5, restarts=1).fit(u, y, max_iter=50)
    assert plain.p_eff_ == plain.n_params
    assert np.sum(m.theta_**2) < np.sum(plain.theta_**2)


def _resonant_system() -> NNOE:
    """y(t) ~ 1.2 y(t-1) - 0.5 y(t-2) + 0.8 tanh(1.5 u(t-2)): second order, delay 2."""
    net = NNOE(2, [1], [2], 3)
    W1 = np.array([[0.3, 0.0, 0.0, 0.0], [0.0, 0.25, 0.0, 0.0], [0.0, 0.0, 1.5, 0.0]])
    w2 = np.array([4.0, -2.0, 0.8, 0.0])
    unit = {
        "u_mean": np.zeros(1),
        "u_std": np.ones(1),
        "y_mean": np.array(0.0),
        "y_std": np.array(1.0),
    }
    net.set_weights(np.r_[W1.ravel(), w2], unit)
    return net


def _resonant_record(seed: int, n: int = 1500) -> tuple[np.ndarray, np.ndarray]:
    """APRBS input and the resonant system's output with 5 % white noise."""
    u = aprbs_like(n, seed=10 + seed)
    y_clean = _resonant_system().simulate(u, [0.0, 0.0])
    y = y_clean + 0.05 * y_clean.std() * np.random.default_rng(seed).normal(size=y_clean.size)
    return u, y


def test_fpe_rejects_too_low_an_order_and_wrong_delays():
    u, y = _resonant_record(seed=0)
    candidates = [(1, [1], [2]), (2, [1], [2]), (3, [3], [2]), (2, [1], [1]), (2, [1], [3])]
    sel = select_structure(u, y, candidates, 3, [3], restarts=2, max_iter=150, n_workers=1)
    by = {(r["na"], tuple(r["nb"]), tuple(r["nk"])): r["fpe"] for r in sel.order_table}
    best = by[(2, (1,), (2,))]
    # Too low an order or a wrong delay cost far more than noise could explain (6 to 17
    # times the true structure's FPE on each of the 12 noise seeds tried, 0..11); the
    # over-parameterised candidate is close (see the next test for which one wins).
    assert by[(1, (1,), (2,))] > 5 * best
    assert by[(2, (1,), (1,))] > 5 * best and by[(2, (1,), (3,))] > 5 * best
    assert by[(3, (3,), (2,))] < 1.1 * best
    assert sel.nk == [2] and sel.na >= 2
    assert by[(sel.na, tuple(sel.nb), tuple(sel.nk))] == min(by.values())


def test_fpe_prefers_the_true_order_to_a_larger_one_in_most_noise_realisations():
    """FPE against the over-parameterised (3, [3], [2]) on 12 noise seeds.

    The larger model always fits the noise a little better (lower MSE), and FPE, like
    AIC, is not consistent: it still picks the larger one for some realisations (here
    seeds 3 and 6, 2 of 12; about 1 in 6 over the seeds tried). Any single seed is
    therefore a coin that numerics could flip; the majority is the property.
    """
    true_wins = mse_favours_larger = 0
    for seed in range(12):
        u, y = _resonant_record(seed)
        sel = select_structure(
            u, y, [(2, [1], [2]), (3, [3], [2])], 3, [3], restarts=1, max_iter=150, n_workers=1
        )
        true_row, larger_row = sel.order_table
        true_wins += (sel.na, sel.nb, sel.nk) == (2, [1], [2])
        mse_favours_larger += larger_row["mse"] < true_row["mse"]
    assert true_wins >= 9
    assert mse_favours_larger >= 9  # what FPE corrects for: the raw MSE picks the larger
