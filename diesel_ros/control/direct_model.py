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

from diesel_ros.fixed_order import dot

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

    Args:
        model: the identified model (or a stand-in of the same shape).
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
        self._horizon = self._plan_horizon()
        self._horizon_signals = {e[0] for entries, _ in self._horizon for e in entries}

    @property
    def delay(self) -> int:
        """The delay d of the identified model, in samples."""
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

    @property
    def plans(self) -> dict[str, tuple[list[tuple[str, int]], list[int], Any]]:
        """Per sub-model: (regressor as (signal, lag) pairs, positions of T(t-1), net).

        What :mod:`.kernels_model` packs into arrays. Do not modify.
        """
        return {name: (p.entries, p.pump_lag1, p.net) for name, p in self._plans.items()}

    @property
    def horizon(self) -> list[tuple[list[tuple[str, int, int, int]], bool]]:
        """The opacity prediction plan, one item per predicted sample k+1..k+d-1.

        Each: the regressor entries (signal, time relative to k, kind (``KIND_*``),
        samples back from that signal's newest value) and whether any of them can
        depend on T(k-1). Do not modify.
        """
        return self._horizon

    # -- helpers -------------------------------------------------------------------------
    @staticmethod
    def _phi(plan: _Plan, t: int, value: Any) -> np.ndarray:
        return np.array([value(s, t - lag) for s, lag in plan.entries])

    def _has_one_step(self, name: str) -> bool:
        plan = self._plans.get(name)
        return plan is not None and bool(plan.pump_lag1)

    def _one_step_sensitivity(self, name: str, history: SignalHistory) -> float:
        """The sensitivity d name(k) / d T(k-1) through ``name``'s sub-model (0 if none)."""
        plan = self._plans.get(name)
        if plan is None or not plan.pump_lag1:
            return 0.0
        k = history.latest(name)
        value = history.value
        phi = np.array([value(s, k - lag) for s, lag in plan.entries])
        g = plan.net.regressor_gradient(phi)
        return float(sum(g[i] for i in plan.pump_lag1))

    # -- DirectModel -----------------------------------------------------------------
    def speed_sensitivity(self, history: SignalHistory) -> float:
        """dR(k)/dT(k-1) from the speed sub-model at the measured regressor of R(k)."""
        return self._one_step_sensitivity("speed", history)

    def predict_opacity(self, history: SignalHistory) -> tuple[float, float]:
        """Run the opacity sub-model from Op(k) to k+d-1; chain rule for d/dT(k-1)."""
        k = history.latest("opacity")
        if self._delay == 1:
            return history.value("opacity", k), self._one_step_sensitivity("opacity", history)
        net = self._plans["opacity"].net
        bufs = {name: history.buffer(name) for name in self._horizon_signals}
        predicted = [history.value("opacity", k)]  # predicted[j] = Op_hat(k+j), j >= 1
        pred_sens = [0.0]  # d Op_hat(k+j) / d T(k-1); the measured Op(k) is fixed
        now_sens: dict[str, float] = {}
        for entries, may_depend in self._horizon:
            # ``back``: samples before the newest value of that signal (pump: k-1, else k)
            phi = np.array([
                predicted[rel] if kind == _PRED
                else (bufs[name][-1 - back] if back < len(bufs[name]) else bufs[name][0])
                for name, rel, kind, back in entries
            ])
            predicted.append(float(net.predict_step(phi)))
            if not may_depend:
                pred_sens.append(0.0)
                continue
            s = np.zeros(len(entries))
            for i, (name, rel, kind, _) in enumerate(entries):
                if kind == _PUMP_NOW:
                    s[i] = 1.0
                elif kind == _PRED:
                    s[i] = pred_sens[rel]
                elif kind == _MEASURED_NOW:
                    if name not in now_sens:
                        now_sens[name] = self._one_step_sensitivity(name, history)
                    s[i] = now_sens[name]
            if s.any():
                g = np.asarray(net.regressor_gradient(phi), dtype=float)
                pred_sens.append(dot(g, s))
            else:
                pred_sens.append(0.0)
        return predicted[-1], pred_sens[-1]

    def _plan_horizon(self) -> list[tuple[list[tuple[str, int, int, int]], bool]]:
        """For each predicted sample k+j (j = 1..d-1): where each regressor comes from.

        Entries are (signal, time relative to k, kind, samples back from that signal's
        newest value): kind says whether the value is a
        prediction (index j), T(k-1) itself (sensitivity 1), a measurement at k (one-step
        sensitivity), or a fixed value (older, or held because it is not known yet).
        The second item is False where no entry can depend on T(k-1): no gradient needed.
        Planned once, so a sample costs the d-1 network calls and little else.
        """
        plan = self._plans["opacity"]
        horizon: list[tuple[list[tuple[str, int, int, int]], bool]] = []
        for j in range(1, self._delay):
            entries: list[tuple[str, int, int, int]] = []
            for name, lag in plan.entries:
                rel = j - lag
                if name == "opacity" and rel > 0:
                    entries.append((name, rel, _PRED, 0))
                elif name == PUMP:
                    entries.append((name, min(rel, -1), _PUMP_NOW if rel == -1 else _FIXED,
                                    max(-1 - rel, 0)))
                elif rel >= 0:
                    entries.append((name, 0, _MEASURED_NOW if rel == 0 else _FIXED, 0))
                else:
                    entries.append((name, rel, _FIXED, -rel))
            may_depend = any(
                kind == _PUMP_NOW
                or (kind == _MEASURED_NOW and self._has_one_step(name))
                or (kind == _PRED and horizon[rel - 1][1])
                for name, rel, kind, _ in entries
            )
            horizon.append((entries, may_depend))
        return horizon


#: Kinds of a regressor entry in the opacity horizon plan (:attr:`NeuralDirectModel.horizon`).
KIND_FIXED, KIND_PRED, KIND_PUMP_NOW, KIND_MEASURED_NOW = 0, 1, 2, 3
_FIXED, _PRED, _PUMP_NOW, _MEASURED_NOW = KIND_FIXED, KIND_PRED, KIND_PUMP_NOW, KIND_MEASURED_NOW


def regressor_entries(sub: Any) -> Sequence[tuple[str, int]]:
    """The (signal, lag) pairs of ``sub``'s regressor, NNSYSID order (for docs and tests)."""
    return list(_Plan(sub).entries)
