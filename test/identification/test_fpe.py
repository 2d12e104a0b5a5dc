"""FPE (with and without weight decay) and its use to pick a model order."""

from __future__ import annotations

import numpy as np
import pytest
from ident_synthetic import aprbs_like

from diesel_ros.identification import NNOE, fpe, select_structure
from diesel_ros.identification.fpe import effective_parameters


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


def test_fpe_picks_the_true_order_and_delay():
    u = aprbs_like(1500, seed=10)
    y_clean = _resonant_system().simulate(u, [0.0, 0.0])
    y = y_clean + 0.05 * y_clean.std() * np.random.default_rng(0).normal(size=y_clean.size)
    candidates = [(1, [1], [2]), (2, [1], [2]), (3, [3], [2]), (2, [1], [1]), (2, [1], [3])]
    sel = select_structure(u, y, candidates, 3, [3], restarts=2, max_iter=150, n_workers=1)
    assert (sel.na, sel.nb, sel.nk) == (2, [1], [2])
    by = {(r["na"], tuple(r["nb"]), tuple(r["nk"])): r["fpe"] for r in sel.order_table}
    best = by[(2, (1,), (2,))]
    # Too low an order or a wrong delay cost far more than noise could explain; the
    # over-parameterised candidate is close (FPE, like AIC, picks it for some noise
    # realisations: about 1 in 4 here, so this realisation is fixed by its seed).
    assert by[(1, (1,), (2,))] > 5 * best
    assert by[(2, (1,), (1,))] > 5 * best and by[(2, (1,), (3,))] > 5 * best
    assert by[(3, (3,), (2,))] < 1.1 * best
