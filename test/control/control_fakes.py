"""Small stand-ins of the identification package's objects, for the control tests."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from diesel_ros.engine.plant import PlantOutput


@dataclass
class FakeNet:
    """y = c . phi + q * phi[0] * phi[-1] + bias: nonlinear, with an exact gradient."""

    na: int
    nb: list[int]
    nk: list[int]
    c: np.ndarray
    q: float = 0.0
    bias: float = 0.0
    calls: list[np.ndarray] = field(default_factory=list)

    @property
    def max_lag(self) -> int:
        return max([self.na] + [k + b - 1 for k, b in zip(self.nk, self.nb, strict=True)])

    def predict_step(self, phi: np.ndarray) -> float:
        phi = np.asarray(phi, dtype=float)
        self.calls.append(phi.copy())
        return float(self.c @ phi + self.q * phi[0] * phi[-1] + self.bias)

    def regressor_gradient(self, phi: np.ndarray) -> np.ndarray:
        phi = np.asarray(phi, dtype=float)
        g = self.c.astype(float).copy()
        g[0] += self.q * phi[-1]
        g[-1] += self.q * phi[0]
        return g


@dataclass
class FakeSub:
    output: str
    inputs: list[str]
    net: FakeNet


@dataclass
class FakeModel:
    delay: int
    submodels: dict[str, FakeSub]


def paper_like_model(delay: int = 4, q: float = 0.0) -> FakeModel:
    """R(k) from R(k-1), R(k-2), T(k-1); Op(k) from Op(k-1), T(k-d), R(k-d), airflow(k-d)."""
    speed = FakeSub("speed", ["pump_position"],
                    FakeNet(2, [1], [1], np.array([1.2, -0.35, 300.0]), bias=30.0))
    opacity = FakeSub("opacity", ["pump_position", "speed", "airflow"],
                      FakeNet(1, [1, 1, 1], [delay] * 3, np.array([0.6, 20.0, 0.002, -30.0]),
                              q=q))
    return FakeModel(delay, {"speed": speed, "opacity": opacity})


class LinearPlant:
    """R(k+1) = a R(k) + b T(k) + c, in rpm; no opacity. The Plant protocol."""

    sample_time = 0.1

    def __init__(self, a: float = 0.8, b: float = 300.0, c: float = 120.0, r0: float = 1200.0):
        self.a, self.b, self.c, self.r0 = a, b, c, r0

    def _out(self) -> PlantOutput:
        return PlantOutput(self.r, 150.0, 0.1, 0.002, 0.0)

    def reset(self, seed: int | None = None) -> PlantOutput:
        self.r = self.r0
        return self._out()

    def step(self, pump_position: float) -> PlantOutput:
        self.r = self.a * self.r + self.b * pump_position + self.c
        return self._out()


class LinearDirectModel:
    """The exact direct model of :class:`LinearPlant` (DirectModel protocol)."""

    delay = 1
    history_depth = 2

    def __init__(self, b: float = 300.0):
        self.b = b

    def speed_sensitivity(self, history: object) -> float:
        return self.b

    def predict_opacity(self, history: object) -> tuple[float, float]:
        return 0.0, 0.0
