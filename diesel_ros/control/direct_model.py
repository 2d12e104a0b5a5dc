"""What the controller needs from the direct model (eqs. (19), (22)), and the adapter.

Specialized training (paper section 3.1) replaces the engine's unknown Jacobian by the
neural model's. At sample k the controller asks two things of the model:

* ``speed_sensitivity(history)``: dR(k)/dT(k-1), from the speed sub-model's regressor
  gradient at the measured regressor of R(k) (series-parallel: measured past speeds
  stand in for the simulated ones, which is the best local Jacobian at hand);
* ``predict_opacity(history)``: (Op_hat(k+d-1), dOp_hat(k+d-1)/dT(k-1)). Because of the
  delay d, the opacity at k+1..k+d-1 depends only on signals already known at time k,
  so the opacity sub-model is run forward d-1 steps from the last *measured* opacity,
  and the sensitivity to T(k-1) is carried along by the chain rule.

``NeuralDirectModel`` implements both on the identification package's NNOE sub-models
(``predict_step(phi)``, ``regressor_gradient(phi)``, NNSYSID regressor order), for any
na / nb / nk. Rules where a structure goes beyond the paper's (6):

* a regressor value later than what is known at time k (a pump position after k-1, a
  measurement after k, happens only when some nk is below d) holds the last known
  value, with zero sensitivity;
* a measured signal at time k that has its own sub-model with a T(k-1) regressor
  contributes that sub-model's one-step sensitivity; cross-couplings through nk = 0
  regressors are ignored (the paper's structure has none).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, Protocol, runtime_checkable

import numpy as np

from .errors import ModelInterfaceError
from .history import SIGNALS, SignalHistory

PUMP = "pump_position"


@runtime_checkable
class DirectModel(Protocol):
    """The direct model as the controller sees it (see the module docstring)."""

    @property
    def delay(self) -> int:
        """d, samples between a pump position and the opacity it causes (>= 1)."""
        ...

    @property
    def history_depth(self) -> int:
        """How many past samples of each signal the model looks back on."""
        ...

    def speed_sensitivity(self, history: SignalHistory) -> float:
        """dR(k)/dT(k-1), rpm per unit pump position; k = newest speed sample."""
        ...

    def predict_opacity(self, history: SignalHistory) -> tuple[float, float]:
        """(Op_hat(k+d-1) in %, dOp_hat(k+d-1)/dT(k-1) in % per unit pump position)."""
        ...


class _Plan:
    """One sub-model's regressor as (signal, lag) pairs in NNSYSID order, and its net."""

    def __init__(self, sub: Any):
        net = sub.net
        inputs = list(sub.inputs)
        nb, nk = list(net.nb), list(net.nk)
        if not (len(nb) == len(nk) == len(inputs)):
            raise ModelInterfaceError(
                f"sub-model {sub.output!r}: {len(inputs)} inputs but nb={nb}, nk={nk}"
            )
        unknown = [s for s in [sub.output, *inputs] if s not in SIGNALS]
        if unknown:
            raise ModelInterfaceError(f"sub-model {sub.output!r}: unknown signals {unknown}")
        entries = [(sub.output, j) for j in range(1, int(net.na) + 1)]
        for name, b, k in zip(inputs, nb, nk, strict=True):
            entries += [(name, int(k) + j) for j in range(int(b))]
        self.output: str = sub.output
        self.net = net
        self.entries: list[tuple[str, int]] = entries
        self.max_lag = max((lag for _, lag in entries), default=0)
        # positions of T(t-1) in the regressor: the one-step sensitivity to T(k-1)
        self.pump_lag1 = [i for i, (s, lag) in enumerate(entries) if s == PUMP and lag == 1]


class NeuralDirectModel:
    """``DirectModel`` on a ``diesel_ros.identification.DieselEngineModel``-like object.

    ``model`` needs ``delay`` (int) and ``submodels`` (dict by output name) of objects with
    ``output``, ``inputs`` and ``net`` (``na``, ``nb``, ``nk``, ``predict_step``,
    ``regressor_gradient``). The speed sub-model must have ``pump_position`` among its
    inputs with nk = 1 (else dR(k)/dT(k-1) is zero or non-causal and eq. (19) has nothing
    to work with); the opacity sub-model must exist.
    """

    def __init__(self, model: Any):
        try:
            delay = int(model.delay)
            subs: Mapping[str, Any] = model.submodels
            self._plans = {name: _Plan(sub) for name, sub in subs.items()}
        except AttributeError as exc:
            raise ModelInterfaceError(f"not a direct model: {exc}") from None
        if delay < 1:
            raise ModelInterfaceError(f"the opacity delay d must be >= 1, got {delay}")
        for name in ("speed", "opacity"):
            if name not in self._plans:
                raise ModelInterfaceError(f"the direct model has no {name!r} sub-model")
        speed = self._plans["speed"]
        if not speed.pump_lag1 or any(s == PUMP and lag < 1 for s, lag in speed.entries):
            raise ModelInterfaceError(
                "the speed sub-model must take pump_position with nk = 1 (R(k) from T(k-1))"
            )
        self._delay = delay
        self._depth = max(p.max_lag for p in self._plans.values()) + delay + 1

    @property
    def delay(self) -> int:
        """d of the identified model."""
        return self._delay

    @property
    def history_depth(self) -> int:
        """Samples of history the regressors reach back, with the prediction horizon."""
        return self._depth

    @property
    def required_signals(self) -> frozenset[str]:
        """Signals the speed and opacity regressors read (the controller must supply them)."""
        direct = {s for name in ("speed", "opacity") for s, _ in self._plans[name].entries}
        chained = {
            s2
            for s in direct
            if s in self._plans and self._plans[s].pump_lag1
            for s2, _ in self._plans[s].entries
        }
        return frozenset(direct | chained)

    # -- helpers -------------------------------------------------------------------------
    @staticmethod
    def _phi(plan: _Plan, t: int, value: Any) -> np.ndarray:
        return np.array([value(s, t - lag) for s, lag in plan.entries])

    def _one_step_sensitivity(self, name: str, history: SignalHistory) -> float:
        """d name(k) / d T(k-1) through ``name``'s own sub-model (0 without one)."""
        plan = self._plans.get(name)
        if plan is None or not plan.pump_lag1:
            return 0.0
        k = history.latest(name)
        phi = self._phi(plan, k, history.value)
        g = np.asarray(plan.net.regressor_gradient(phi), dtype=float)
        return float(sum(g[i] for i in plan.pump_lag1))

    # -- DirectModel -----------------------------------------------------------------
    def speed_sensitivity(self, history: SignalHistory) -> float:
        """dR(k)/dT(k-1) from the speed sub-model at the measured regressor of R(k)."""
        return self._one_step_sensitivity("speed", history)

    def predict_opacity(self, history: SignalHistory) -> tuple[float, float]:
        """Run the opacity sub-model from Op(k) to k+d-1; chain rule for d/dT(k-1)."""
        plan = self._plans["opacity"]
        k = history.latest("opacity")
        k_pump = history.latest(PUMP)
        latest = {s: history.latest(s) for s in SIGNALS if history.has(s)}
        predicted: dict[int, float] = {}
        pred_sens: dict[int, float] = {}
        now_sens: dict[str, float] = {}

        def value(name: str, t: int) -> float:
            if name == "opacity" and t > k:
                return predicted[t]
            return history.value(name, min(t, latest[name]))

        def sens(name: str, t: int) -> float:
            if name == PUMP:
                return 1.0 if t == k_pump else 0.0
            if name == "opacity" and t > k:
                return pred_sens[t]
            if t != latest[name]:
                return 0.0  # older measurements, or a held value
            if name not in now_sens:
                now_sens[name] = self._one_step_sensitivity(name, history)
            return now_sens[name]

        if self._delay == 1:
            return history.value("opacity", k), sens("opacity", k)
        net = plan.net
        for t in range(k + 1, k + self._delay):
            phi = self._phi(plan, t, value)
            predicted[t] = float(net.predict_step(phi))
            s = [sens(name, t - lag) for name, lag in plan.entries]
            if any(s):
                g = np.asarray(net.regressor_gradient(phi), dtype=float)
                pred_sens[t] = float(g @ np.asarray(s))
            else:
                pred_sens[t] = 0.0
        t_end = k + self._delay - 1
        return predicted[t_end], pred_sens[t_end]


def regressor_entries(sub: Any) -> Sequence[tuple[str, int]]:
    """The (signal, lag) pairs of ``sub``'s regressor, NNSYSID order (for docs and tests)."""
    return list(_Plan(sub).entries)
