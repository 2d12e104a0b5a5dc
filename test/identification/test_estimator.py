"""The NNOE as a scikit-learn style estimator, its multi-record fit, its BLAS threads."""

from __future__ import annotations

import numpy as np
import pytest
from ident_synthetic import aprbs_like, known_nnoe
from threadpoolctl import threadpool_info, threadpool_limits

from diesel_ros.nnsysid import NNOE, IdentificationError, NotFittedError, clone
from diesel_ros.nnsysid import nnoe as nnoe_module


def _data(n: int = 300, seed: int = 1) -> tuple[np.ndarray, np.ndarray]:
    net = known_nnoe()
    u = aprbs_like(n, seed=seed)
    return u, net.simulate(u, [0.0])


def test_get_params_returns_the_constructor_arguments_and_set_params_changes_them() -> None:
    m = NNOE(2, (1, 2), (1, 0), 4, weight_decay=0.1, seed=3, restarts=2, init="random",
             narx_iter=7, rel_tol=1e-5)
    assert m.get_params() == {"na": 2, "nb": (1, 2), "nk": (1, 0), "hidden": 4,
                              "weight_decay": 0.1, "seed": 3, "restarts": 2,
                              "init": "random", "narx_iter": 7, "rel_tol": 1e-5,
                              "screen_iter": 0}
    assert NNOE(**m.get_params()).get_params() == m.get_params()
    assert m.set_params(hidden=6, seed=9) is m
    assert (m.hidden, m.seed) == (6, 9)
    with pytest.raises(IdentificationError, match="no parameter 'hiden'"):
        m.set_params(hiden=3)


def test_clone_is_unfitted_with_equal_but_separate_parameters() -> None:
    u, y = _data()
    m = NNOE(1, [1], [1], 3, restarts=1).fit(u, y, max_iter=5)
    c = clone(m)
    assert c.get_params() == m.get_params() and c is not m
    assert not hasattr(c, "theta_")
    c.nb.append(2)  # a deep copy: the original's list is its own
    assert m.nb == [1]
    refit = clone(m).fit(u, y, max_iter=5)
    np.testing.assert_array_equal(refit.theta_, m.theta_)  # same parameters, same fit


def test_fit_is_fit_segments_of_one_record_bit_for_bit() -> None:
    u, y = _data()
    a = NNOE(1, [1], [1], 3, restarts=2).fit(u, y, max_iter=20)
    b = NNOE(1, [1], [1], 3, restarts=2).fit_segments([(u, y)], max_iter=20)
    np.testing.assert_array_equal(a.theta_, b.theta_)
    assert a.mse_ == b.mse_ and a.fpe_ == b.fpe_
    for key, value in a.scaling_.items():
        np.testing.assert_array_equal(value, b.scaling_[key])


def test_a_structure_changed_after_fit_asks_for_a_new_fit() -> None:
    u, y = _data()
    m = NNOE(1, [1], [1], 3, restarts=1).fit(u, y, max_iter=5)
    m.set_params(na=2)
    with pytest.raises(NotFittedError, match="structure changed"):
        m.simulate(u, y[:2])
    m.set_params(na=1, seed=5)  # back to the fitted structure; the seed is not structure
    assert m.simulate(u, y[:1]).shape == y.shape


def test_records_are_named_in_errors_of_a_multi_record_fit() -> None:
    u, y = _data()
    with pytest.raises(IdentificationError, match="record 2: y contains NaN"):
        NNOE(1, [1], [1], 3).fit_segments([(u, y), (u, np.full_like(y, np.nan))])
    with pytest.raises(IdentificationError, match="record 2 has 1 samples"):
        NNOE(1, [1], [1], 3).fit_segments([(u, y), (u[:1], y[:1])])
    with pytest.raises(IdentificationError, match="no records"):
        NNOE(1, [1], [1], 3).fit_segments([])


def _blas_threads() -> list[int]:
    return [int(i["num_threads"]) for i in threadpool_info() if i["user_api"] == "blas"]


def test_the_solves_run_on_one_blas_thread_and_the_callers_limit_comes_back(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Whatever the caller set (here two threads), LM runs on one; after fit, two again."""
    if not _blas_threads():
        pytest.skip("no BLAS library that threadpoolctl can see")
    seen: list[list[int]] = []
    real = nnoe_module.marquardt

    def watching(*args, **kwargs):  # type: ignore[no-untyped-def]
        seen.append(_blas_threads())
        return real(*args, **kwargs)

    class Watching(nnoe_module.Marquardt):
        def run(self, max_iter: int):  # type: ignore[no-untyped-def]
            seen.append(_blas_threads())
            return super().run(max_iter)

    monkeypatch.setattr(nnoe_module, "marquardt", watching)
    monkeypatch.setattr(nnoe_module, "Marquardt", Watching)
    u, y = _data()
    with threadpool_limits(2, user_api="blas"):
        assert set(_blas_threads()) == {2}
        NNOE(1, [1], [1], 3, restarts=2).fit(u, y, max_iter=5)
        assert set(_blas_threads()) == {2}, "fit did not restore the caller's BLAS threads"
    assert len(seen) == 5  # NARX start and OE screening of both restarts, the best goes on
    assert all(set(threads) == {1} for threads in seen), seen


def test_the_limit_is_restored_when_a_fit_fails() -> None:
    if not _blas_threads():
        pytest.skip("no BLAS library that threadpoolctl can see")
    u, y = _data()
    with threadpool_limits(2, user_api="blas"):
        with pytest.raises(IdentificationError):
            NNOE(1, [1], [1], 3).fit_segments([(u, y), (u[:1], y[:1])])
        assert set(_blas_threads()) == {2}


def test_validate_checks_now_what_fit_would_check() -> None:
    m = NNOE(1, [1], [1], 3)
    assert m.validate() is m
    with pytest.raises(IdentificationError, match="hidden must be a positive integer"):
        m.set_params(hidden=0).validate()
    with pytest.raises(IdentificationError, match="nb and nk must be sequences"):
        NNOE(1, 2, [1], 3).validate()
