"""Exhaust opacity at the opacimeter: our assumption, not part of the published model.

The mean-value model gives the air-fuel equivalence ratio ``lambda`` but no smoke, so we
add the simplest model that shows what the paper's controller has to fight:

1. Smoke at the exhaust valve rises steeply as the mixture nears the smoke limit
   (``lambda`` about 1.15-1.3 in the literature):
   ``Op_ss = Op_max / (1 + exp((lambda - lambda_50) / s))``. (Opacity relates to the
   soot absorption coefficient ``k`` over the path ``L`` by ``N = 100 (1 - e^(-k L))``;
   the logistic curve stands in for both steps.)
2. A first-order lag (about 0.2 s) for the mixing in the exhaust system and the sensor.
3. A pure transport delay (0.3 s by default) from the exhaust valves to the opacimeter.

With Ts = 0.1 s a pump step applied from sample k first shows in the opacity of sample
k + 4 (three samples of transport delay, then the lag rising): the ``d = 4`` of eq. (6),
``Op(k) = NN_OP(Op(k-1), T(k-4), R(k-4), m(k-4))``. The engine updates the model every
integrator sub-step, so delay and lag do not depend on the sample time.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterable
from typing import NamedTuple

from diesel_ros.engine.params import EngineConfig


def steady_state_opacity(
    lambda_: float, opacity_max: float, lambda_50: float, slope: float
) -> float:
    """Opacity of a mixture at ``lambda_`` after full mixing, %: the logistic smoke curve."""
    z = (lambda_ - lambda_50) / slope
    if z > 700.0:  # exp would overflow; the mixture is lean, no smoke
        return 0.0
    return opacity_max / (1.0 + math.exp(z))


def lag_step(lagged: float, u0: float, u1: float, decay: float, ramp: float) -> float:
    """The lag after one sub-step whose input goes linearly from ``u0`` to ``u1``.

    Exact for that first-order-hold input, which keeps the lag second-order accurate
    like the integrator around it. (Numba-compatible: the integrator runs it compiled.)
    """
    return decay * lagged + (1.0 - decay) * u0 + ramp * (u1 - u0)


class OpacityConstants(NamedTuple):
    """What the compiled integrator needs to run the smoke curve and the lag itself."""

    opacity_max: float
    lambda_50: float
    slope: float
    decay: float
    ramp: float


class Opacimeter:
    """Lag and transport delay between the exhaust valves and the opacity reading.

    :meth:`update` is called once per integrator sub-step of length ``step`` with the
    ``lambda`` at that instant; :attr:`reading` is what the opacimeter shows now.
    """

    def __init__(self, config: EngineConfig, step: float) -> None:
        # exact discretisation of the lag for an input linear over each sub-step
        decay = math.exp(-step / config.opacity_lag) if config.opacity_lag > 0.0 else 0.0
        #: Smoke curve and lag, fixed for the meter's life; the integrator takes them whole.
        self.constants = OpacityConstants(
            opacity_max=config.opacity_max,
            lambda_50=config.opacity_lambda_50,
            slope=config.opacity_slope,
            decay=decay,
            ramp=1.0 - config.opacity_lag * (1.0 - decay) / step,
        )
        self._delay_steps = round(config.opacity_delay / step)
        self._lagged = 0.0
        self._line: deque[float] = deque(maxlen=self._delay_steps + 1)

    @property
    def lagged(self) -> float:
        """The lagged opacity at the exhaust valves now (before the transport delay), %."""
        return self._lagged

    @property
    def delay_steps(self) -> int:
        """Transport delay in integrator sub-steps."""
        return self._delay_steps

    def steady(self, lambda_: float) -> float:
        """:func:`steady_state_opacity` with this opacimeter's parameters."""
        k = self.constants
        return steady_state_opacity(lambda_, k.opacity_max, k.lambda_50, k.slope)

    def reset(self, lambda_: float) -> None:
        """Settle lag and delay line at the steady opacity of ``lambda_``."""
        self._lagged = self.steady(lambda_)
        self._line.clear()
        self._line.extend([self._lagged] * (self._delay_steps + 1))

    def update(self, lambda_start: float, lambda_end: float) -> None:
        """Advance one sub-step over which the exhaust ``lambda`` goes from start to end."""
        self._lagged = lag_step(
            self._lagged, self.steady(lambda_start), self.steady(lambda_end),
            self.constants.decay, self.constants.ramp,
        )  # fmt: skip
        self._line.append(self._lagged)

    def extend(self, lagged: Iterable[float]) -> None:
        """Take sub-steps whose lag the integrator computed already (its last is kept)."""
        self._line.extend(lagged)
        self._lagged = self._line[-1]

    @property
    def reading(self) -> float:
        """Opacity at the opacimeter, %: the lagged opacity ``delay`` seconds ago."""
        return self._line[0]
