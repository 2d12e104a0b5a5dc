"""The identified model behind the engine node's Plant protocol (paper section 3.2).

The paper trains its controller against the neural model instead of the engine; this
class makes the interconnected model of eq. (6) a drop-in plant: ``step(T)`` advances
every sub-model one sample, each fed the others' outputs. A neural model extrapolates
badly outside its training data, so the pump position is clamped to 0..1 and every
neural output is clipped to its training range widened by a margin; both are counted
(``clamped_inputs``, ``clipped_outputs``) so a run can tell how often it happened.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from ..engine.plant import PlantOutput
from ..engine.pump import fuel_mass_flow
from ..nnsysid.errors import IdentificationError
from .engine_model import PUMP, DieselEngineModel, engine_default_u_f_max_mg

_OUTPUTS = ("speed", "intake_pressure", "airflow", "opacity")


class NeuralEnginePlant:
    """A :class:`~diesel_ros.engine.plant.Plant` running a :class:`DieselEngineModel`.

    Args:
        model: the identified model (needs speed, intake_pressure, airflow and opacity).
        sample_time: Ts of the node; must equal the model's (its dynamics are per sample).
        initial_pump_position: T held before sample 0; ``reset`` starts at its steady state.
        u_f_max_mg: pump map's full-travel fuel for fuel_flow; default the model's, else
            the engine's ``EngineConfig.u_f_max``.
        clip_margin: outputs are clipped to [min - m (max - min), max + m (max - min)] of
            the training data.
        settle_steps: at most this many samples are iterated to find the steady state.
    """

    def __init__(
        self,
        model: DieselEngineModel,
        sample_time: float,
        initial_pump_position: float,
        *,
        u_f_max_mg: float | None = None,
        clip_margin: float = 0.1,
        settle_steps: int = 5000,
    ) -> None:
        missing = [s for s in _OUTPUTS if s not in model.submodels]
        if missing:
            raise IdentificationError(f"the model has no sub-model for {missing}")
        if not math.isclose(sample_time, model.sample_time, rel_tol=1e-6):
            raise IdentificationError(
                f"sample_time {sample_time} s differs from the model's {model.sample_time} s; "
                "identify a model at this sample time"
            )
        if not 0.0 <= initial_pump_position <= 1.0:
            raise IdentificationError(
                f"initial_pump_position must lie in [0, 1], got {initial_pump_position}"
            )
        self.model = model
        self._ts = float(sample_time)
        self.initial_pump_position = float(initial_pump_position)
        self.u_f_max_mg = float(
            u_f_max_mg
            if u_f_max_mg is not None
            else model.u_f_max_mg or engine_default_u_f_max_mg()
        )
        self._limits = model.output_limits(clip_margin)
        self._settle_steps = int(settle_steps)
        self._plans = [
            (name, model.submodels[name].net, model.submodels[name].entries) for name in model.order
        ]
        self._depth = model.max_lag + 1
        self._hist: dict[str, deque[float]] = {
            s: deque(maxlen=self._depth) for s in (PUMP, *model.submodels)
        }
        self._steady_cache: dict[float, dict[str, float]] = {}
        self.clamped_inputs = 0
        self.clipped_outputs = dict.fromkeys(_OUTPUTS, 0)
        self.settled = False
        self._T = self.initial_pump_position
        self._last: PlantOutput | None = None

    @property
    def sample_time(self) -> float:
        """Ts in seconds."""
        return self._ts

    def _advance(self, T: float, count: bool) -> dict[str, float]:
        """Append T(k), compute every output at k+1, append them; returns the new sample."""
        hist = self._hist
        hist[PUMP].append(T)
        new: dict[str, float] = {}
        for name, net, entries in self._plans:
            phi = np.array(
                [
                    (new[s] if s in new else hist[s][-1]) if lag == 0 else hist[s][-lag]
                    for s, lag in entries
                ]
            )
            value = net.predict_step(phi)
            lo, hi = self._limits.get(name, (-math.inf, math.inf))
            if not math.isfinite(value):
                value = hist[name][-1]
                if count and name in self.clipped_outputs:
                    self.clipped_outputs[name] += 1
            elif value < lo or value > hi:
                value = min(max(value, lo), hi)
                if count and name in self.clipped_outputs:
                    self.clipped_outputs[name] += 1
            new[name] = value
        for name, value in new.items():
            hist[name].append(value)
        return new

    def _steady_state(self, T: float) -> dict[str, float]:
        """Iterate the model at constant T until no output moves (1e-9 of its std).

        The iteration starts from each output's training mean (always known: it is the
        network's output scaling).
        """
        if T in self._steady_cache:
            return self._steady_cache[T]
        scale = {}
        for name, sub in self.model.submodels.items():
            mean, std = float(sub.net.scaling_["y_mean"]), float(sub.net.scaling_["y_std"])
            self._hist[name].extend([mean] * self._depth)
            scale[name] = std
        self._hist[PUMP].extend([T] * self._depth)
        self.settled = False
        new: dict[str, float] = {}
        for _ in range(self._settle_steps):
            before = {n: self._hist[n][-1] for n in self.model.submodels}
            new = self._advance(T, count=False)
            if all(abs(new[n] - before[n]) <= 1e-9 * scale[n] for n in new):
                self.settled = True
                break
        state = {n: float(self._hist[n][-1]) for n in self.model.submodels}
        self._steady_cache[T] = state
        return state

    def _output(self, T: float) -> PlantOutput:
        h = self._hist
        speed = h["speed"][-1]
        return PlantOutput(
            speed=float(speed),
            intake_pressure=float(h["intake_pressure"][-1]),
            airflow=float(h["airflow"][-1]),
            fuel_flow=float(fuel_mass_flow(T, speed, self.u_f_max_mg)),
            opacity=float(h["opacity"][-1]),
        )

    def reset(self, seed: int | None = None) -> PlantOutput:
        """Steady state at the initial pump position (the model is noise-free: seed unused)."""
        T = self.initial_pump_position
        state = self._steady_state(T)
        for name, value in state.items():
            self._hist[name].extend([value] * self._depth)
        self._hist[PUMP].extend([T] * self._depth)
        self.clamped_inputs = 0
        self.clipped_outputs = dict.fromkeys(_OUTPUTS, 0)
        self._T = T
        self._last = self._output(T)
        return self._last

    def step(self, pump_position: float) -> PlantOutput:
        """Hold ``pump_position`` for one period and return the next sample.

        A value outside 0..1 is clamped, a non-finite one replaced by the last pump
        position; both are counted in ``clamped_inputs``.
        """
        if self._last is None:
            self.reset()
        T = float(pump_position)
        if not math.isfinite(T):
            T = self._T
            self.clamped_inputs += 1
        elif T < 0.0 or T > 1.0:
            T = min(max(T, 0.0), 1.0)
            self.clamped_inputs += 1
        self._advance(T, count=True)
        self._T = T
        self._last = self._output(T)
        return self._last
