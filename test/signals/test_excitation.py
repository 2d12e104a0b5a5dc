"""Excitation signals: ranges, hold times, determinism, incremental == batch."""

from __future__ import annotations

import numpy as np
import pytest

from diesel_ros.signals.excitation import (
    ExcitationError,
    ExcitationGenerator,
    aprbs,
    chirp,
    make_excitation,
    prbs,
    steps,
)

TS = 0.1
N = 3000
KINDS = {
    "aprbs": {"low": 0.1, "high": 0.8, "min_hold": 0.5, "max_hold": 5.0},
    "prbs": {"low": 0.2, "high": 0.7, "min_hold": 0.5, "max_hold": 3.0},
    "steps": {"levels": [0.2, 0.5, 0.3, 0.7], "hold": 5.0},
    "chirp": {"low": 0.2, "high": 0.6, "f0": 0.01, "f1": 1.0, "duration": 60.0},
}


def _holds(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Levels and lengths (samples) of the constant runs of ``x``, last run dropped."""
    edges = np.flatnonzero(np.diff(x)) + 1
    starts = np.r_[0, edges]
    return x[starts[:-1]], np.diff(starts)


def test_aprbs_levels_and_holds() -> None:
    x = aprbs(N, TS, low=0.1, high=0.8, min_hold=0.5, max_hold=5.0, seed=1)
    assert x.shape == (N,) and x.dtype == float
    assert x.min() >= 0.1 and x.max() <= 0.8
    levels, lengths = _holds(x)
    assert lengths.min() >= 5 and lengths.max() <= 50
    assert len(set(levels)) > 0.9 * len(levels)  # amplitude-modulated: many levels
    assert levels.max() - levels.min() > 0.5  # covers the range


def test_prbs_two_levels_on_the_hold_grid() -> None:
    x = prbs(N, TS, low=0.2, high=0.7, min_hold=0.5, max_hold=3.0, seed=2)
    assert set(np.unique(x)) == {0.2, 0.7}
    levels, lengths = _holds(x)
    assert np.all(lengths % 5 == 0)  # whole 0.5 s grid cells
    assert lengths.min() >= 5 and lengths.max() <= 30
    assert np.all(levels[1:] != levels[:-1])  # every hold ends in a switch


def test_steps_hold_each_level_then_repeat() -> None:
    x = steps(25, TS, levels=[0.2, 0.5, 0.3], hold=0.4)
    expected = np.repeat([0.2, 0.5, 0.3, 0.2, 0.5, 0.3, 0.2], 4)[:25]
    assert np.array_equal(x, expected)
    y = steps(6, TS, levels=[0.2, 0.9], hold=[0.1, 0.2])
    assert np.array_equal(y, [0.2, 0.9, 0.9, 0.2, 0.9, 0.9])


def test_chirp_sweeps_about_its_mean() -> None:
    x = chirp(N, TS, low=0.2, high=0.6, f0=0.01, f1=1.0, duration=60.0)
    assert x[0] == pytest.approx(0.4)
    assert x.min() >= 0.2 - 1e-12 and x.max() <= 0.6 + 1e-12
    assert x.min() < 0.21 and x.max() > 0.59
    crossings = np.flatnonzero(np.diff(np.sign(x - 0.4)) != 0)
    early = np.sum(crossings < 150)  # first 15 s: slow
    late = np.sum((crossings >= 450) & (crossings < 600))  # 45..60 s: fast
    assert late > 4 * early
    same = make_excitation("chirp", N, TS, mean=0.4, amplitude=0.2, f0=0.01, f1=1.0, duration=60.0)
    assert np.allclose(same, x)


@pytest.mark.parametrize("kind", list(KINDS))
def test_incremental_equals_batch(kind: str) -> None:
    batch = make_excitation(kind, 700, TS, 5, **KINDS[kind])
    gen = ExcitationGenerator(kind, TS, 5, **KINDS[kind])
    incremental = np.array([gen.value(k) for k in range(700)])
    assert np.array_equal(incremental, batch)
    # random access and re-reading give the same values, in any order
    again = ExcitationGenerator(kind, TS, 5, **KINDS[kind])
    assert again.value(650) == batch[650] and again.value(3) == batch[3]
    assert np.array_equal(again.values(700), batch)


@pytest.mark.parametrize("kind", ["aprbs", "prbs"])
def test_same_seed_same_signal_other_seed_other_signal(kind: str) -> None:
    a = make_excitation(kind, 500, TS, 11, **KINDS[kind])
    b = make_excitation(kind, 500, TS, 11, **KINDS[kind])
    c = make_excitation(kind, 500, TS, 12, **KINDS[kind])
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    longer = make_excitation(kind, 900, TS, 11, **KINDS[kind])
    assert np.array_equal(longer[:500], a)  # the run length does not change the signal


def test_zero_samples() -> None:
    for kind, params in KINDS.items():
        assert make_excitation(kind, 0, TS, 0, **params).shape == (0,)


@pytest.mark.parametrize(
    ("kind", "params", "message"),
    [
        ("noise", {}, "unknown excitation kind"),
        ("aprbs", {"low": 0.1, "high": 0.8, "min_hold": 0.5}, "missing max_hold"),
        ("aprbs", {**KINDS["aprbs"], "hold": 1.0}, "unknown hold"),
        ("aprbs", {**KINDS["aprbs"], "low": 0.9}, "low .* below high"),
        ("aprbs", {**KINDS["aprbs"], "high": 1.2}, "high must be a pump position"),
        ("aprbs", {**KINDS["aprbs"], "min_hold": 0.0}, "min_hold must be > 0"),
        ("prbs", {**KINDS["prbs"], "max_hold": 0.2}, "max_hold .* >= min_hold"),
        ("prbs", {**KINDS["prbs"], "low": float("nan")}, "low must be finite"),
        ("steps", {"levels": [], "hold": 1.0}, "at least one"),
        ("steps", {"levels": [0.2, 1.5], "hold": 1.0}, r"levels\[1\]"),
        ("steps", {"levels": [0.2, 0.5], "hold": [1.0]}, "1 durations for 2 levels"),
        ("steps", {"levels": "0.2", "hold": 1.0}, "list of numbers"),
        ("chirp", {**KINDS["chirp"], "f1": 6.0}, "Nyquist"),
        ("chirp", {**KINDS["chirp"], "duration": 0.0}, "duration must be > 0"),
        ("chirp", {"mean": 0.9, "amplitude": 0.2, "f0": 0.1, "f1": 1.0, "duration": 1.0}, "mean"),
    ],
)
def test_bad_parameters_raise(kind: str, params: dict, message: str) -> None:
    with pytest.raises(ExcitationError, match=message):
        make_excitation(kind, 10, TS, 0, **params)
    assert issubclass(ExcitationError, ValueError)


def test_bad_sample_time_seed_and_index() -> None:
    with pytest.raises(ExcitationError, match="sample_time"):
        ExcitationGenerator("aprbs", 0.0, 0, **KINDS["aprbs"])
    with pytest.raises(ExcitationError, match="seed"):
        ExcitationGenerator("aprbs", TS, -1, **KINDS["aprbs"])
    gen = ExcitationGenerator("aprbs", TS, 0, **KINDS["aprbs"])
    with pytest.raises(ExcitationError, match="k must be"):
        gen.value(-1)
    with pytest.raises(ExcitationError, match="n_samples"):
        gen.values(2.5)  # type: ignore[arg-type]
