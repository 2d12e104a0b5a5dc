"""Stand-in direct models with the identification package's sub-model API.

The controller is written against ``DieselEngineModel``-like objects (see
:mod:`~diesel_ros.control.direct_model`). Until an identified model exists, and for the
benchmark and tests, this module provides objects of the same shape:

* :class:`RegressorNet`: a one-hidden-layer tanh net (plus a linear part) with the NNOE
  step API, ``predict_step(phi)`` and ``regressor_gradient(phi)`` on raw regressors;
* :func:`paper_structure_model`: random nets in the paper's structure (6), for timing;
* :func:`fit_surrogate`: a quick least-squares fit of the paper's structure to recorded
  engine data. The hidden layer is random and fixed (seeded), only the output layer is
  solved, in one ``lstsq``: a one-step (series-parallel) ARX-like model with tanh
  features, good enough for local Jacobians and a d-1 step opacity prediction, with no
  iterative training. It is not the paper's NNOE identification (section 2).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import SimpleNamespace

import numpy as np

from .direct_model import regressor_entries


@dataclass
class RegressorNet:
    """y = y_c + y_s (v . tanh(A phi_n + b) + a . phi_n + c), phi_n = (phi - mu) / sd."""

    na: int
    nb: list[int]
    nk: list[int]
    mu: np.ndarray
    sd: np.ndarray
    A: np.ndarray
    b: np.ndarray
    v: np.ndarray
    a: np.ndarray
    c: float = 0.0
    y_c: float = 0.0
    y_s: float = 1.0

    @property
    def max_lag(self) -> int:
        """Largest lag in the regressor."""
        lags = [self.na] + [k + n - 1 for k, n in zip(self.nk, self.nb, strict=True)]
        return max(lags)

    def __post_init__(self) -> None:
        # Fold the normalisation into raw-unit weights once: a sample then costs one
        # matrix-vector product, as the identified NNOE's raw weights do.
        self._A = self.A / self.sd
        self._b = self.b - self._A @ self.mu
        self._v = self.y_s * self.v
        self._a = self.y_s * self.a / self.sd
        self._c = self.y_c + self.y_s * (self.c - (self.a / self.sd) @ self.mu)

    def raw_weights(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
        """(A, b, v, a, c) in raw units: y = v . tanh(A phi + b) + a . phi + c (read only)."""
        return self._A, self._b, self._v, self._a, self._c

    def predict_step(self, phi: np.ndarray) -> float:
        """One-step output for the raw regressor ``phi`` (NNSYSID order)."""
        return float(self._v @ np.tanh(self._A @ phi + self._b) + self._a @ phi + self._c)

    def regressor_gradient(self, phi: np.ndarray) -> np.ndarray:
        """The gradient d predict_step / d phi, raw units."""
        h = np.tanh(self._A @ phi + self._b)
        grad: np.ndarray = (self._v * (1.0 - h * h)) @ self._A + self._a
        return grad


@dataclass
class SubModel:
    """One MISO sub-model: ``output`` from ``inputs`` through ``net``."""

    output: str
    inputs: list[str]
    net: RegressorNet


@dataclass
class SurrogateModel:
    """``delay`` and ``submodels`` by output name, like ``DieselEngineModel``."""

    delay: int
    submodels: dict[str, SubModel] = field(default_factory=dict)


#: The paper's structure (6): R(k) from R(k-1), R(k-2), T(k-1); Op(k) from Op(k-1),
#: T(k-d), R(k-d), airflow(k-d). (output, inputs, na, nb, nk-or-"d")
PAPER_STRUCTURE: tuple[tuple[str, tuple[str, ...], int, tuple[int, ...], tuple[int | str, ...]],
                       ...] = (
    ("speed", ("pump_position",), 2, (1,), (1,)),
    ("opacity", ("pump_position", "speed", "airflow"), 1, (1, 1, 1), ("d", "d", "d")),
)

_SCALES = {"speed": (1500.0, 400.0), "opacity": (5.0, 10.0), "pump_position": (0.4, 0.2),
           "airflow": (0.2, 0.1), "intake_pressure": (180.0, 60.0)}


def _random_net(rng: np.random.Generator, output: str, inputs: Sequence[str], na: int,
                nb: Sequence[int], nk: Sequence[int], hidden: int) -> RegressorNet:
    signals = [output] * na + [s for s, n in zip(inputs, nb, strict=True) for _ in range(n)]
    mu = np.array([_SCALES[s][0] for s in signals])
    sd = np.array([_SCALES[s][1] for s in signals])
    n = len(signals)
    y_c, y_s = _SCALES[output]
    return RegressorNet(na, list(nb), list(nk), mu, sd,
                        rng.normal(0, 1 / np.sqrt(n), (hidden, n)), rng.normal(0, 0.3, hidden),
                        rng.normal(0, 0.5 / np.sqrt(hidden), hidden), rng.normal(0, 0.3, n),
                        0.0, y_c, y_s)


def paper_structure_model(delay: int = 4, hidden: int = 5, seed: int = 0) -> SurrogateModel:
    """Random nets in the paper's structure (6) with plausible signal scales (for timing)."""
    rng = np.random.default_rng(seed)
    model = SurrogateModel(delay)
    for output, inputs, na, nb, nk in PAPER_STRUCTURE:
        nks = [delay if k == "d" else int(k) for k in nk]
        model.submodels[output] = SubModel(
            output, list(inputs), _random_net(rng, output, inputs, na, nb, nks, hidden))
    return model


def fit_surrogate(
    data: Mapping[str, np.ndarray],
    delay: int = 4,
    hidden: int = 20,
    seed: int = 0,
    ridge: float = 1e-6,
    structure: Sequence[tuple[str, Sequence[str], int, Sequence[int], Sequence[int | str]]]
    = PAPER_STRUCTURE,
) -> SurrogateModel:
    """Fit each sub-model of ``structure`` to recorded signals by one least-squares solve.

    ``data`` maps signal names (``pump_position``, ``speed``, ``airflow``, ``opacity``, ...)
    to equally long arrays on the sample grid, T(k) being the command held over [k, k+1].
    Regressors are measured values (series-parallel).
    """
    rng = np.random.default_rng(seed)
    model = SurrogateModel(delay)
    for output, inputs, na, nb, nk in structure:
        nks = [delay if k == "d" else int(k) for k in nk]
        shape = SimpleNamespace(output=output, inputs=list(inputs),
                                net=SimpleNamespace(na=na, nb=list(nb), nk=nks))
        entries = regressor_entries(shape)
        lag_max = max(lag for _, lag in entries)
        y = np.asarray(data[output], dtype=float)
        t = np.arange(lag_max, len(y))
        phi = np.column_stack([np.asarray(data[s], dtype=float)[t - lag] for s, lag in entries])
        mu, sd = phi.mean(axis=0), phi.std(axis=0) + 1e-9
        y_c, y_s = float(y[t].mean()), float(y[t].std() + 1e-9)
        x = (phi - mu) / sd
        A = rng.normal(0.0, 1.0 / np.sqrt(x.shape[1]), (hidden, x.shape[1]))
        b = rng.normal(0.0, 0.5, hidden)
        feats = np.hstack([np.tanh(x @ A.T + b), x, np.ones((len(x), 1))])
        target = (y[t] - y_c) / y_s
        theta = np.linalg.solve(feats.T @ feats + ridge * len(x) * np.eye(feats.shape[1]),
                                feats.T @ target)
        net = RegressorNet(na, list(nb), nks, mu, sd, A, b, theta[:hidden],
                           theta[hidden:-1], float(theta[-1]), y_c, y_s)
        model.submodels[output] = SubModel(output, list(inputs), net)
    return model
