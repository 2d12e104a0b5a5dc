"""The interconnected neural Diesel model of the paper's eq. (6).

    R(k)  = NN_R (R(k-1), R(k-2), T(k-1))
    P(k)  = NN_P (P(k-1), R(k-1))
    Op(k) = NN_Op(Op(k-1), T(k-4), R(k-4), airflow(k-4))

plus an airflow sub-model airflow(k) = NN_m(R, P) so that the complete model runs from the
pump position T alone (the paper feeds Op the measured airflow during identification and
does not say how it is estimated in simulation). Each sub-model is an :class:`NNOE`
identified on measured inputs; :meth:`DieselEngineModel.simulate` connects them, every
sub-model being fed the *simulated* outputs of the others, as the paper does for its
Figures 3-8. The structures shown are the paper's; the identified ones are what the
selection picked (see ``report.json``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..engine.params import EngineConfig, EngineParams
from ..nnsysid.errors import IdentificationError
from ..nnsysid.nnoe import NNOE

PUMP = "pump_position"
SIGNALS = ("pump_position", "speed", "intake_pressure", "airflow", "fuel_flow", "opacity")
#: Cylinders the pump map's fuel per cycle and cylinder is counted over: the engine's.
N_CYL = EngineParams().n_cyl
#: What an output can physically be, whatever the data: opacity is the share of the
#: opacimeter's light the smoke blocks, 0 to 100 %. The clips of
#: :meth:`DieselEngineModel.output_limits` never reach beyond it. Without it a recurrent
#: opacity network may run below 0 %: the shipped model's did, and it fell into a period-2
#: cycle between -6 % and +23 % at every steady speed from 1 170 to 1 240 rpm, where
#: clipping at 0 % leaves it at 0 to 0.2 %. Speed, pressure and airflow have no such entry:
#: a model may hold them in other units or as deviations from an operating point.
PHYSICAL_RANGES: dict[str, tuple[float, float]] = {"opacity": (0.0, 100.0)}


def engine_default_u_f_max_mg() -> float:
    """Full-travel fuel of the virtual engine's pump map (``EngineConfig.u_f_max``), mg.

    The last resort for fuel_flow when neither the caller nor the data give the
    constant: the value a record of the virtual engine was made with by default.
    """
    return float(EngineConfig().u_f_max)


def pump_fuel_flow(
    pump_position: np.ndarray, speed_rpm: np.ndarray, u_f_max_mg: float
) -> np.ndarray:
    """Fuel mass flow of the pump map, kg/s (eq. (3)), vectorised.

    The same formula as :func:`diesel_ros.engine.pump.fuel_mass_flow`, written for arrays:
    ``u_f = u_f_max T`` mg per cycle and cylinder, ``mdot_f = 1e-6 u_f w n_cyl / (4 pi)``.
    """
    w = np.asarray(speed_rpm, dtype=float) * np.pi / 30.0
    return 1e-6 * u_f_max_mg * np.asarray(pump_position, dtype=float) * w * N_CYL / (4.0 * np.pi)


@dataclass
class SubModel:
    """One neural sub-model: ``output(k) = net(regressor of output and inputs)``."""

    output: str
    inputs: tuple[str, ...]
    net: NNOE = field(repr=False)

    def __post_init__(self) -> None:
        self.inputs = tuple(self.inputs)
        unknown = [s for s in (self.output, *self.inputs) if s not in SIGNALS]
        if unknown:
            raise IdentificationError(f"unknown signal names {unknown}; use {SIGNALS}")
        if len(self.inputs) != self.net.n_inputs:
            raise IdentificationError(
                f"sub-model {self.output}: {len(self.inputs)} input names for a network "
                f"with {self.net.n_inputs} inputs"
            )

    @property
    def entries(self) -> list[tuple[str, int]]:
        """The regressor as (signal, lag) pairs, NNSYSID order."""
        out = [(self.output, j) for j in range(1, self.net.na + 1)]
        for name, b, k in zip(self.inputs, self.net.nb, self.net.nk, strict=True):
            out += [(name, k + j) for j in range(b)]
        return out

    def regressor_names(self) -> list[str]:
        """e.g. ``["speed(k-1)", "speed(k-2)", "pump_position(k-1)"]``."""
        return self.net.regressor_names(self.output, self.inputs)


def _evaluation_order(submodels: Mapping[str, SubModel]) -> list[str]:
    """Order in which to compute one sample: producers of lag-0 inputs first."""
    needs = {
        name: {s for s, lag in sub.entries if lag == 0 and s in submodels and s != name}
        for name, sub in submodels.items()
    }
    order: list[str] = []
    while needs:
        ready = [n for n, deps in needs.items() if deps <= set(order)]
        if not ready:
            raise IdentificationError(f"sub-models depend on each other at lag 0: {sorted(needs)}")
        for n in ready:
            order.append(n)
            del needs[n]
    return order


class DieselEngineModel:
    """Interconnected neural model of the engine; its only external input is T.

    Args:
        submodels: the sub-models, keyed by output name or as a sequence.
        sample_time: Ts in seconds of the data the sub-models were identified on.
        u_f_max_mg: pump map's full-travel fuel (mg/cycle/cylinder) if known, to give
            fuel_flow; None leaves fuel_flow out of simulations.
        signal_ranges: per signal (min, max) of the training data, for the plant's clips.
        info: free-form metadata stored with the model (identification settings...).
    """

    def __init__(
        self,
        submodels: Mapping[str, SubModel] | Sequence[SubModel],
        sample_time: float,
        *,
        u_f_max_mg: float | None = None,
        signal_ranges: Mapping[str, Sequence[float]] | None = None,
        info: Mapping[str, Any] | None = None,
    ) -> None:
        subs = list(submodels.values()) if isinstance(submodels, Mapping) else list(submodels)
        self.submodels: dict[str, SubModel] = {s.output: s for s in subs}
        if len(self.submodels) != len(subs):
            raise IdentificationError("two sub-models have the same output")
        produced = set(self.submodels) | {PUMP}
        for sub in subs:
            missing = [s for s in sub.inputs if s not in produced]
            if missing:
                raise IdentificationError(
                    f"sub-model {sub.output} reads {missing}, which no sub-model produces"
                )
        if not sample_time > 0:
            raise IdentificationError(f"sample_time must be > 0, got {sample_time}")
        self.sample_time = float(sample_time)
        self.u_f_max_mg = None if u_f_max_mg is None else float(u_f_max_mg)
        self.signal_ranges = {
            k: (float(v[0]), float(v[1])) for k, v in (signal_ranges or {}).items()
        }
        self.info = dict(info or {})
        self.order = _evaluation_order(self.submodels)
        self.last_clips: dict[str, int] = {}
        self._plans = {name: sub.entries for name, sub in self.submodels.items()}

    @property
    def delay(self) -> int:
        """d: samples from a pump position to the opacity it affects (opacity's T delay)."""
        sub = self.submodels.get("opacity")
        if sub is None:
            raise IdentificationError("the model has no opacity sub-model, so no delay d")
        lags = [lag for s, lag in sub.entries if s == PUMP]
        if not lags:
            lags = [lag for s, lag in sub.entries if s != "opacity"]
        return int(min(lags)) if lags else 0

    @property
    def max_lag(self) -> int:
        """Deepest regressor lag of any sub-model."""
        return max(sub.net.max_lag for sub in self.submodels.values())

    @property
    def outputs(self) -> list[str]:
        """Signals the model computes (sub-model outputs, plus fuel_flow if known)."""
        out = list(self.submodels)
        if self.u_f_max_mg is not None and "fuel_flow" not in out:
            out.append("fuel_flow")
        return out

    def output_limits(self, margin: float = 0.1) -> dict[str, tuple[float, float]]:
        """Per sub-model output, its training range widened by ``margin`` of its span.

        A model built without ``signal_ranges`` falls back on its network's output
        scaling, mean +- 6 standard deviations (wider than any training record's range).
        Either is then cut to the output's :data:`PHYSICAL_RANGES`: a margin below a
        training minimum of 0 % opacity is room for the network to run negative, not data.
        """
        limits = {}
        for name, sub in self.submodels.items():
            if name in self.signal_ranges:
                lo, hi = self.signal_ranges[name]
            else:
                mean, std = float(sub.net.scaling_["y_mean"]), float(sub.net.scaling_["y_std"])
                lo, hi = mean - 6.0 * std, mean + 6.0 * std
            pad = margin * (hi - lo)
            low, high = PHYSICAL_RANGES.get(name, (-np.inf, np.inf))
            limits[name] = (max(lo - pad, low), min(hi + pad, high))
        return limits

    def simulate(
        self,
        pump_position: np.ndarray,
        initial: Mapping[str, np.ndarray],
        *,
        clip_margin: float | None = 0.1,
    ) -> dict[str, np.ndarray]:
        """Free-run simulation of the interconnected model from the pump position alone.

        Args:
            pump_position: T(0..N-1).
            initial: per sub-model output, its first samples (at least ``na`` of them,
                typically the first ``max_lag`` measurements); they are copied to the
                result and the model computes the rest. Inputs before sample 0 are held
                at their sample-0 value.
            clip_margin: each output is clipped to its training range widened by this
                fraction of the span, as :class:`NeuralEnginePlant` does (a network
                extrapolates poorly and a recurrent one can find a spurious equilibrium
                far outside its data); None simulates the bare networks. How many
                samples were clipped is in ``self.last_clips``.

        Returns:
            Signal name -> (N,) array: pump_position, every sub-model output and, when
            ``u_f_max_mg`` is known, fuel_flow from the pump map and simulated speed.
        """
        T = np.asarray(pump_position, dtype=float)
        if T.ndim != 1 or T.size == 0:
            raise IdentificationError(f"pump_position must be a non-empty 1-D array, got {T.shape}")
        if not np.all(np.isfinite(T)):
            raise IdentificationError("pump_position contains NaN or infinite values")
        N = T.size
        series, start = self._initial_series(T, initial)
        limits = (
            self.output_limits(clip_margin)
            if clip_margin is not None
            else dict.fromkeys(self.submodels, (-np.inf, np.inf))
        )
        clips = dict.fromkeys(self.submodels, 0)
        steps = [
            (name, self.submodels[name].net, self._plans[name], *limits[name])
            for name in self.order
        ]
        for k in range(N):
            for name, net, plan, lo, hi in steps:
                if k < start[name]:
                    continue
                phi = np.array([series[s][k - lag if k >= lag else 0] for s, lag in plan])
                value = net.predict_step(phi)
                if not lo <= value <= hi:
                    value = min(max(value, lo), hi)
                    clips[name] += 1
                series[name][k] = value
        self.last_clips = clips
        out = {name: np.asarray(values) for name, values in series.items()}
        if self.u_f_max_mg is not None and "speed" in out and "fuel_flow" not in out:
            out["fuel_flow"] = pump_fuel_flow(T, out["speed"], self.u_f_max_mg)
        return out

    def _initial_series(
        self, T: np.ndarray, initial: Mapping[str, np.ndarray]
    ) -> tuple[dict[str, list[float]], dict[str, int]]:
        """Per signal, its series to fill (T whole, outputs from their initial samples).

        Also, per sub-model output, the first sample the model computes.
        """
        N = T.size
        series: dict[str, list[float]] = {PUMP: T.tolist()}
        start: dict[str, int] = {}
        for name, sub in self.submodels.items():
            y0 = np.atleast_1d(np.asarray(initial.get(name, ()), dtype=float))
            n0 = y0.size
            if n0 < sub.net.na or n0 > N or not np.all(np.isfinite(y0)):
                raise IdentificationError(
                    f"initial[{name!r}] must hold {sub.net.na}..{N} finite samples, got {n0}"
                )
            start[name] = n0
            series[name] = y0.tolist() + [0.0] * (N - n0)
        return series, start

    def __repr__(self) -> str:
        parts = ", ".join(
            f"{n}: {s.regressor_names()} H={s.net.hidden}" for n, s in self.submodels.items()
        )
        return f"DieselEngineModel({parts})"
