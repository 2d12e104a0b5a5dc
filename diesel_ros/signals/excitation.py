"""Identification input signals: pump positions that excite the engine for section 2.

An output-error neural model only learns the behaviour its data show, so the excitation
must visit the whole pump range (levels) and the whole band of engine dynamics (hold
times from shorter than the fastest time constant to longer than the slowest):

- ``aprbs``: amplitude-modulated PRBS, random levels in ``[low, high]`` held for random
  durations in ``[min_hold, max_hold]`` s, the usual choice for nonlinear models;
- ``prbs``: two levels ``low``/``high`` alternating, each held a random whole number of
  ``min_hold`` grid cells up to ``max_hold`` s;
- ``steps``: ``levels`` held in turn for ``hold`` s each (one duration, or one per level),
  repeated from the first after the last;
- ``chirp``: a sine about ``(low + high) / 2`` with amplitude ``(high - low) / 2`` (or
  given ``mean`` and ``amplitude``) whose frequency sweeps linearly from ``f0`` to ``f1``
  Hz in ``duration`` s, then back down, and so on, with continuous phase.

Every signal is defined sample by sample, so :class:`ExcitationGenerator` serves a node
that publishes one value per sample without knowing the run length, and the batch
functions (:func:`aprbs`, ...) return exactly the same values as arrays. Random signals
are drawn segment by segment from a seeded generator: the same seed gives the same
signal, however it is read.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Callable, Iterator, Mapping, Sequence
from typing import Any, Protocol

import numpy as np

KINDS = ("aprbs", "prbs", "steps", "chirp")


class ExcitationError(ValueError):
    """An unknown signal kind or a parameter the signal cannot be built with."""


class ExcitationGenerator:
    """One excitation signal, read sample by sample (:meth:`value`) or as an array.

    ``ExcitationGenerator(kind, sample_time, seed, **params)`` with the parameters of the
    kind (see the module docstring); ``seed`` is ignored by ``steps`` and ``chirp``.
    """

    def __init__(self, kind: str, sample_time: float, seed: int = 0, **params: Any) -> None:
        if kind not in _BUILDERS:
            raise ExcitationError(f"unknown excitation kind {kind!r}; use one of {KINDS}")
        self.kind = kind
        self.sample_time = _positive("sample_time", sample_time)
        self.seed = _seed(seed)
        self.params = dict(params)
        self._signal = _BUILDERS[kind](self.sample_time, self.seed, params)

    def value(self, k: int) -> float:
        """Pump position of sample ``k`` (k = 0, 1, ...)."""
        return self._signal.value(_index("k", k))

    def values(self, n_samples: int) -> np.ndarray:
        """Pump positions of samples ``0 .. n_samples - 1``."""
        return self._signal.values(_index("n_samples", n_samples))


def make_excitation(
    kind: str, n_samples: int, sample_time: float, seed: int = 0, **params: Any
) -> np.ndarray:
    """``n_samples`` pump positions of the signal ``kind`` ("aprbs", "prbs", "steps", "chirp")."""
    return ExcitationGenerator(kind, sample_time, seed, **params).values(n_samples)


def aprbs(
    n_samples: int,
    sample_time: float,
    *,
    low: float,
    high: float,
    min_hold: float,
    max_hold: float,
    seed: int,
) -> np.ndarray:
    """Random levels in ``[low, high]``, each held a random ``[min_hold, max_hold]`` s."""
    return make_excitation(
        "aprbs", n_samples, sample_time, seed,
        low=low, high=high, min_hold=min_hold, max_hold=max_hold,
    )  # fmt: skip


def prbs(
    n_samples: int,
    sample_time: float,
    *,
    low: float,
    high: float,
    min_hold: float,
    max_hold: float,
    seed: int,
) -> np.ndarray:
    """``low``/``high`` alternating, each held a random multiple of ``min_hold`` s."""
    return make_excitation(
        "prbs", n_samples, sample_time, seed,
        low=low, high=high, min_hold=min_hold, max_hold=max_hold,
    )  # fmt: skip


def steps(
    n_samples: int, sample_time: float, *, levels: Sequence[float], hold: float | Sequence[float]
) -> np.ndarray:
    """``levels`` held in turn for ``hold`` s each, repeated after the last."""
    return make_excitation("steps", n_samples, sample_time, levels=levels, hold=hold)


def chirp(
    n_samples: int,
    sample_time: float,
    *,
    low: float,
    high: float,
    f0: float,
    f1: float,
    duration: float,
) -> np.ndarray:
    """Sine between ``low`` and ``high`` sweeping ``f0`` -> ``f1`` Hz in ``duration`` s."""
    return make_excitation(
        "chirp", n_samples, sample_time, low=low, high=high, f0=f0, f1=f1, duration=duration
    )


# -- signal shapes ------------------------------------------------------------------


class _Signal(Protocol):
    """What every shape offers, so the generator reads any kind the same way."""

    def value(self, k: int) -> float: ...

    def values(self, n: int) -> np.ndarray: ...


class _PiecewiseConstant:
    """Levels held for whole numbers of samples, segments drawn lazily in order."""

    def __init__(self, segments: Iterator[tuple[float, int]]) -> None:
        self._source = segments
        self._starts: list[int] = []  # first sample of each segment
        self._levels: list[float] = []
        self._end = 0  # first sample not covered yet

    def _cover(self, n: int) -> None:
        while self._end < n:
            level, length = next(self._source)
            self._starts.append(self._end)
            self._levels.append(level)
            self._end += length

    def value(self, k: int) -> float:
        self._cover(k + 1)
        return self._levels[bisect.bisect_right(self._starts, k) - 1]

    def values(self, n: int) -> np.ndarray:
        self._cover(n)
        lengths = np.diff([*self._starts, self._end])
        return np.repeat(np.array(self._levels, dtype=float), lengths)[:n]


class _Chirp:
    """Sine whose frequency runs a triangle between f0 and f1 with half-period ``duration``."""

    def __init__(
        self,
        sample_time: float,
        mean: float,
        amplitude: float,
        f0: float,
        f1: float,
        duration: float,
    ) -> None:
        self._ts, self._mean, self._amp = sample_time, mean, amplitude
        self._f0, self._f1, self._d = f0, f1, duration

    def _cycles(self, t: np.ndarray) -> np.ndarray:
        """Phase in cycles: the integral of the instantaneous frequency from 0 to t."""
        f0, f1, d = self._f0, self._f1, self._d
        sweep = (f1 - f0) / (2.0 * d)
        periods, tau = np.divmod(t, 2.0 * d)
        up = np.minimum(tau, d)  # time spent on the rising half of this period
        down = np.maximum(tau - d, 0.0)  # and on the falling half
        return (
            periods * (f0 + f1) * d
            + f0 * up + sweep * up * up
            + f1 * down - sweep * down * down
        )  # fmt: skip

    def values(self, n: int) -> np.ndarray:
        t = np.arange(n, dtype=float) * self._ts
        return self._mean + self._amp * np.sin(2.0 * math.pi * self._cycles(t))

    def value(self, k: int) -> float:
        # the same array arithmetic as values(), so both agree to the last bit
        t = np.array([float(k)]) * self._ts
        return float((self._mean + self._amp * np.sin(2.0 * math.pi * self._cycles(t)))[0])


# -- builders: parameters checked here, once --------------------------------------


def _build_aprbs(sample_time: float, seed: int, params: Mapping[str, Any]) -> _PiecewiseConstant:
    p = _params("aprbs", params, ("low", "high", "min_hold", "max_hold"))
    low, high = _range(p)
    min_n, max_n = _holds(p, sample_time)
    rng = np.random.default_rng(seed)

    def segments() -> Iterator[tuple[float, int]]:
        while True:
            length = int(rng.integers(min_n, max_n + 1))
            yield float(rng.uniform(low, high)), length

    return _PiecewiseConstant(segments())


def _build_prbs(sample_time: float, seed: int, params: Mapping[str, Any]) -> _PiecewiseConstant:
    p = _params("prbs", params, ("low", "high", "min_hold", "max_hold"))
    low, high = _range(p)
    grid, _ = _holds(p, sample_time)  # samples per grid cell
    max_cells = max(1, math.floor(p["max_hold"] / p["min_hold"] + 1e-9))
    rng = np.random.default_rng(seed)

    def segments() -> Iterator[tuple[float, int]]:
        level = high if rng.integers(2) else low
        while True:
            yield level, grid * int(rng.integers(1, max_cells + 1))
            level = low if level == high else high

    return _PiecewiseConstant(segments())


def _build_steps(sample_time: float, seed: int, params: Mapping[str, Any]) -> _PiecewiseConstant:
    del seed  # deterministic by construction
    _params("steps", params, ("levels", "hold"), numbers=False)
    levels = _number_list("levels", params["levels"])
    if not levels:
        raise ExcitationError("levels must hold at least one pump position")
    for i, level in enumerate(levels):
        _unit(f"levels[{i}]", level)
    raw_hold = params["hold"]
    if isinstance(raw_hold, Sequence) and not isinstance(raw_hold, str):
        holds = _number_list("hold", raw_hold)
        if len(holds) != len(levels):
            raise ExcitationError(f"hold has {len(holds)} durations for {len(levels)} levels")
    else:
        holds = [_number("hold", raw_hold)] * len(levels)
    lengths = []
    for i, hold in enumerate(holds):
        _positive(f"hold[{i}]", hold)
        lengths.append(max(1, round(hold / sample_time)))

    def segments() -> Iterator[tuple[float, int]]:
        while True:
            yield from zip(levels, lengths, strict=True)

    return _PiecewiseConstant(segments())


def _build_chirp(sample_time: float, seed: int, params: Mapping[str, Any]) -> _Chirp:
    del seed  # deterministic by construction
    if "mean" in params or "amplitude" in params:
        p = _params("chirp", params, ("mean", "amplitude", "f0", "f1", "duration"))
        mean, amplitude = p["mean"], p["amplitude"]
        if amplitude < 0.0:
            raise ExcitationError(f"amplitude must be >= 0, got {amplitude}")
        _unit("mean - amplitude", mean - amplitude)
        _unit("mean + amplitude", mean + amplitude)
    else:
        p = _params("chirp", params, ("low", "high", "f0", "f1", "duration"))
        low, high = _range(p)
        mean, amplitude = 0.5 * (low + high), 0.5 * (high - low)
    for name in ("f0", "f1"):
        if p[name] < 0.0:
            raise ExcitationError(f"{name} must be >= 0 Hz, got {p[name]}")
    nyquist = 0.5 / sample_time
    if max(p["f0"], p["f1"]) > nyquist:
        raise ExcitationError(
            f"chirp frequencies must not exceed the Nyquist frequency {nyquist:g} Hz "
            f"of sample_time {sample_time:g} s, got f0={p['f0']}, f1={p['f1']}"
        )
    duration = _positive("duration", p["duration"])
    return _Chirp(sample_time, mean, amplitude, p["f0"], p["f1"], duration)


_BUILDERS: dict[str, Callable[[float, int, Mapping[str, Any]], _Signal]] = {
    "aprbs": _build_aprbs,
    "prbs": _build_prbs,
    "steps": _build_steps,
    "chirp": _build_chirp,
}


# -- parameter checks ---------------------------------------------------------------


def _params(
    kind: str, params: Mapping[str, Any], names: tuple[str, ...], numbers: bool = True
) -> dict[str, float]:
    """Exactly ``names`` must be given; as finite floats unless ``numbers`` is False."""
    missing = [n for n in names if n not in params]
    unknown = sorted(str(n) for n in params if n not in names)
    if missing or unknown:
        parts = [f"missing {', '.join(missing)}" if missing else "",
                 f"unknown {', '.join(unknown)}" if unknown else ""]  # fmt: skip
        raise ExcitationError(
            f"{kind} parameters: {'; '.join(p for p in parts if p)} (expects {', '.join(names)})"
        )
    return {n: _number(n, params[n]) for n in names} if numbers else {}


def _number(name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise ExcitationError(f"{name} must be a number, got {value!r}")
    number = float(value)
    if not math.isfinite(number):
        raise ExcitationError(f"{name} must be finite, got {value!r}")
    return number


def _number_list(name: str, value: object) -> list[float]:
    if isinstance(value, str) or not isinstance(value, Sequence | np.ndarray):
        raise ExcitationError(f"{name} must be a list of numbers, got {value!r}")
    return [_number(f"{name}[{i}]", v) for i, v in enumerate(value)]


def _positive(name: str, value: object) -> float:
    number = _number(name, value)
    if number <= 0.0:
        raise ExcitationError(f"{name} must be > 0, got {value!r}")
    return number


def _unit(name: str, value: float) -> float:
    if not 0.0 <= value <= 1.0:
        raise ExcitationError(f"{name} must be a pump position in [0, 1], got {value!r}")
    return value


def _range(p: Mapping[str, float]) -> tuple[float, float]:
    low, high = _unit("low", p["low"]), _unit("high", p["high"])
    if not low < high:
        raise ExcitationError(f"low ({low}) must be below high ({high})")
    return low, high


def _holds(p: Mapping[str, float], sample_time: float) -> tuple[int, int]:
    """Hold bounds in whole samples (at least one)."""
    min_hold = _positive("min_hold", p["min_hold"])
    max_hold = _positive("max_hold", p["max_hold"])
    if max_hold < min_hold:
        raise ExcitationError(f"max_hold ({max_hold}) must be >= min_hold ({min_hold})")
    return max(1, round(min_hold / sample_time)), max(1, round(max_hold / sample_time))


def _seed(seed: object) -> int:
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ExcitationError(f"seed must be an integer >= 0, got {seed!r}")
    return int(seed)


def _index(name: str, k: object) -> int:
    if isinstance(k, bool) or not isinstance(k, int | np.integer) or k < 0:
        raise ExcitationError(f"{name} must be an integer >= 0, got {k!r}")
    return int(k)
