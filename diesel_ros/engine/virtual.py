"""The virtual engine: the ``physics`` plant behind the engine node.

It stands in for the paper's test bench. Each :meth:`VirtualEngine.step` holds the pump
position for one sample period while fixed-step RK4 integrates the mean-value model
(:mod:`~diesel_ros.engine.mvem`), the pump with its governors
(:mod:`~diesel_ros.engine.pump`) and the opacimeter (:mod:`~diesel_ros.engine.opacity`),
then reads the five outputs the paper measured, with optional seeded noise. The sample
step runs compiled (:mod:`~diesel_ros.engine.integrator`). Fixed-step
RK4 rather than an adaptive solver because every sample costs the same, the result is
bit-for-bit repeatable, and at 2 ms it is both stable (limit about 5 ms, set by the
exhaust manifold) and accurate (outputs within 2e-5 of full scale of 0.1 ms steps).
"""

from __future__ import annotations

import importlib.util
import math
import numbers
from collections.abc import Callable

import numpy as np

from diesel_ros.engine.mvem import (
    Load,
    OperatingPoint,
    State,
    build_rhs,
    model_constants,
    proportional_wastegate,
    solve_steady_state,
    steady_residual,
)
from diesel_ros.engine.opacity import Opacimeter
from diesel_ros.engine.params import EngineConfig, EngineError, EngineParams
from diesel_ros.engine.plant import PlantOutput
from diesel_ros.engine.pump import RPM_TO_RAD_S, fuel_constants, make_fuel_law

#: The published steady point at 800 rpm (docs/ENGINE.md), the steady-state solver's
#: last-resort starting guess.
_IDLE_GUESS = State(800.0 * RPM_TO_RAD_S, 101.43e3, 109.75e3, 2050.2)
#: Steady states remembered (pump position and load -> state) before the cache restarts.
_CACHE_SIZE = 256


class EngineInputError(EngineError, ValueError):
    """A pump position the engine cannot apply (not a finite number)."""


class SteadyStateError(EngineError, RuntimeError):
    """No steady operating point was found for a pump position and load."""


class VirtualEngine:
    """Mean-value Diesel engine sampled every ``config.sample_time`` (the Plant protocol).

    Outputs are those of :class:`~diesel_ros.engine.plant.PlantOutput`: speed R (rpm),
    intake pressure P = p_im (kPa), inlet air flow = compressor flow (kg/s), injected fuel
    flow (kg/s) and opacity at the opacimeter (%, delayed). Noise is added to these
    published values only; :attr:`true_output` keeps the noise-free sample.
    ``compiled=False`` integrates interpreted (same bits, no numba import: see
    :func:`_rk4_sample`).
    """

    def __init__(
        self, config: EngineConfig | None = None, params: EngineParams | None = None,
        *, compiled: bool = True,
    ) -> None:
        self.config = config if config is not None else EngineConfig()
        self.params = params if params is not None else EngineParams()
        cfg = self.config
        self._substeps = cfg.substeps
        self._h = cfg.sample_time / self._substeps
        # (limit Pa, band Pa) of the boost limiter; an infinite limit never opens.
        self._wastegate = (
            (cfg.wastegate_limit_kpa * 1e3, cfg.wastegate_band_kpa * 1e3)
            if cfg.wastegate_enabled
            else (math.inf, 1.0)
        )
        wastegate = proportional_wastegate(*self._wastegate)
        self._rhs = build_rhs(self.params, make_fuel_law(cfg), wastegate)
        self._model_constants = model_constants(self.params)
        self._fuel_constants = fuel_constants(cfg)
        self._opacimeter = Opacimeter(cfg, self._h)
        self._lag = np.empty(self._substeps)  # the opacimeter's lag after each sub-step
        self._rk4_sample = _rk4_sample(compiled)
        self._steady_cache: dict[tuple[float, Load], State] = {}
        self.reset()

    # -- Plant protocol -------------------------------------------------------------

    @property
    def sample_time(self) -> float:
        """Ts in seconds."""
        return self.config.sample_time

    def reset(self, seed: int | None = None) -> PlantOutput:
        """Settle at the steady state of the initial pump position; returns sample 0.

        ``seed`` reseeds the measurement noise (default ``config.noise_seed``); the load
        returns to the configured one.
        """
        cfg = self.config
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int) or seed < 0):
            raise EngineInputError(f"seed must be an integer >= 0 or None, got {seed!r}")
        self._rng = np.random.default_rng(cfg.noise_seed if seed is None else seed)
        self._base_load: Load = (cfg.load_a, cfg.load_b, cfg.load_c)
        self._time = 0.0
        self._sample_index = 0
        self._clamped_count = 0
        self._pump_position = cfg.initial_pump_position
        self._state = self._steady(self._pump_position, self.load)
        self._opacimeter.reset(self.lambda_)
        return self._publish()

    def step(self, pump_position: float) -> PlantOutput:
        """Hold ``pump_position`` (clamped to 0..1) for one sample; returns the next sample.

        Raises :class:`EngineInputError` for a value that is not a finite number; a
        finite value outside 0..1 is clamped and counted in :attr:`clamped_count`.
        """
        pump_position = self._checked(pump_position)
        self._pump_position = pump_position
        self._state = self._integrate(self._state, pump_position, self.load)
        self._sample_index += 1
        self._time = self._sample_index * self.config.sample_time
        return self._publish()

    # -- state and signals ----------------------------------------------------------

    @property
    def time(self) -> float:
        """Simulated time of the last sample, s (sample index times Ts)."""
        return self._time

    @property
    def sample_index(self) -> int:
        """Index k of the last sample returned (0 after :meth:`reset`)."""
        return self._sample_index

    @property
    def state(self) -> State:
        """The model state now (w rad/s, p_im Pa, p_em Pa, w_tc rad/s)."""
        return self._state

    @property
    def clamped_count(self) -> int:
        """Pump positions outside 0..1 clamped since the last :meth:`reset`."""
        return self._clamped_count

    @property
    def pump_position(self) -> float:
        """The pump position last applied (after clamping)."""
        return self._pump_position

    @property
    def operating_point(self) -> OperatingPoint:
        """Every model signal at the current state and pump position."""
        op = self._rhs(*self._state, self._pump_position, *self.load, full=True)
        assert isinstance(op, OperatingPoint)
        return op

    @property
    def lambda_(self) -> float:
        """Air-fuel equivalence ratio now (``inf`` when no fuel is injected)."""
        return self._rhs(*self._state, self._pump_position, *self.load)[4]

    def lambda_at(self, pump_position: float) -> float:
        """Air-fuel ratio the current state would have with ``pump_position`` (0..1).

        Fuel acts at once while air follows with the boost, so this is the lambda of
        the first instant after a pump move: what a smoke limiter has to bound.
        """
        pump_position = min(1.0, max(0.0, self._finite(pump_position)))
        return self._rhs(*self._state, pump_position, *self.load)[4]

    @property
    def true_output(self) -> PlantOutput:
        """The last sample without measurement noise."""
        return self._true_output

    # -- load -----------------------------------------------------------------------

    @property
    def load(self) -> Load:
        """Load coefficients (a, b, c) in force now, with the configured load step added."""
        a, b, c = self._base_load
        return (a + self._load_step_torque(self._time), b, c)

    def set_load(
        self, a: float | None = None, b: float | None = None, c: float | None = None
    ) -> None:
        """Change the load ``M_load = a + b w + c w^2`` from the next step on.

        Coefficients left ``None`` keep their value; configured load steps still add on
        top. :meth:`reset` restores the configured load.
        """
        old = self._base_load
        new = tuple(old[i] if v is None else float(v) for i, v in enumerate((a, b, c)))
        if not all(math.isfinite(v) for v in new):
            raise EngineInputError(f"load coefficients must be finite, got {new}")
        self._base_load = (new[0], new[1], new[2])

    def load_torque(self, speed_rpm: float) -> float:
        """Load torque at ``speed_rpm`` with the load in force now, N m."""
        a, b, c = self.load
        w = speed_rpm * RPM_TO_RAD_S
        return a + b * w + c * w * w

    def _load_step_torque(self, time_s: float) -> float:
        torque = 0.0
        for step_time, step_torque in self.config.load_steps:
            if time_s >= step_time - 1e-9:
                torque = step_torque
        return torque

    # -- steady states --------------------------------------------------------------

    def steady_state(self, pump_position: float, load: Load | None = None) -> PlantOutput:
        """Noise-free outputs at the steady state of ``pump_position`` (clamped to 0..1).

        ``load`` defaults to the load in force now; the opacity is the settled one. The
        engine's own state is untouched (steady states are solved once and cached).
        """
        state = self.steady_model_state(pump_position, load)
        op = self.steady_operating_point(pump_position, load)
        return self._output(state, op, self._opacimeter.steady(op.lambda_))

    def steady_model_state(self, pump_position: float, load: Load | None = None) -> State:
        """The model state (w, p_im, p_em, w_tc) at the steady state of ``pump_position``."""
        pump_position = min(1.0, max(0.0, self._finite(pump_position)))
        return self._steady(pump_position, self.load if load is None else load)

    def steady_operating_point(
        self, pump_position: float, load: Load | None = None
    ) -> OperatingPoint:
        """Every model signal at the steady state of ``pump_position``."""
        pump_position = min(1.0, max(0.0, self._finite(pump_position)))
        load = self.load if load is None else load
        op = self._rhs(*self._steady(pump_position, load), pump_position, *load, full=True)
        assert isinstance(op, OperatingPoint)
        return op

    def _steady(self, pump_position: float, load: Load) -> State:
        """Steady state: settle by integration, then polish with Newton's method."""
        key = (pump_position, load)
        if key in self._steady_cache:
            return self._steady_cache[key]
        state = self._nearest_cached(pump_position, load)
        for settle_s in (3.0, 30.0):
            state = self._settle(state, pump_position, load, settle_s)
            solved = solve_steady_state(self._rhs, pump_position, load, state)
            if solved is not None:
                if len(self._steady_cache) >= _CACHE_SIZE:
                    self._steady_cache.clear()
                self._steady_cache[key] = solved
                return solved
        residual = steady_residual(self._rhs, state, pump_position, load)
        if residual < 1e-6:  # settled, only Newton's last digits failed (a governor kink)
            self._steady_cache[key] = state
            return state
        raise SteadyStateError(
            f"no steady state found for pump position {pump_position} and load {load} "
            f"(residual {residual:.3g} 1/s)"
        )

    def _nearest_cached(self, pump_position: float, load: Load) -> State:
        same_load = [
            (abs(t - pump_position), s) for (t, ld), s in self._steady_cache.items() if ld == load
        ]
        return min(same_load)[1] if same_load else _IDLE_GUESS

    def _settle(self, state: State, pump_position: float, load: Load, seconds: float) -> State:
        for _ in range(max(1, round(seconds / self.config.sample_time))):
            state = self._integrate(state, pump_position, load, opacity=False)
        return state

    # -- internals ------------------------------------------------------------------

    def _integrate(
        self, state: State, pump_position: float, load: Load, opacity: bool = True
    ) -> State:
        """Classical RK4 over one sample period (compiled, :mod:`.integrator`).

        The opacimeter is fed every sub-step with the ``lambda`` of the first and last
        RK4 stages (start and predicted end of the sub-step, no extra evaluation).
        """
        meter = self._opacimeter
        w, p_im, p_em, w_tc = self._rk4_sample(
            *state, pump_position, *load, self._model_constants, self._fuel_constants,
            *self._wastegate, self._h, meter.lagged, meter.constants, self._lag,
        )  # fmt: skip
        if opacity:
            meter.extend(self._lag.tolist())
        return State(w, p_im, p_em, w_tc)

    def _publish(self) -> PlantOutput:
        op = self.operating_point
        self._true_output = self._output(self._state, op, self._opacimeter.reading)
        return self._noisy(self._true_output)

    @staticmethod
    def _output(state: State, op: OperatingPoint, opacity: float) -> PlantOutput:
        return PlantOutput(
            speed=state.w / RPM_TO_RAD_S,
            intake_pressure=state.p_im * 1e-3,
            airflow=op.mdot_c,
            fuel_flow=op.mdot_f,
            opacity=opacity,
        )

    def _noisy(self, out: PlantOutput) -> PlantOutput:
        std = self.config.noise_std
        relative = self.config.noise_airflow_relative
        if not any(std.values()) and not relative:
            return out
        values = out.as_dict()
        std["airflow"] += relative * abs(values["airflow"])
        draws = self._rng.standard_normal(len(values))
        return PlantOutput(
            **{k: v + std[k] * float(z) for (k, v), z in zip(values.items(), draws, strict=True)}
        )

    @staticmethod
    def _finite(value: object) -> float:
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise EngineInputError(f"pump position must be a number, got {value!r}")
        number = float(value)
        if not math.isfinite(number):
            raise EngineInputError(f"pump position must be finite, got {value!r}")
        return number

    def _checked(self, pump_position: float) -> float:
        number = self._finite(pump_position)
        if number < 0.0 or number > 1.0:
            self._clamped_count += 1
            return min(1.0, max(0.0, number))
        return number


def _rk4_sample(compiled: bool) -> Callable[..., tuple[float, float, float, float]]:
    """The integrator's sample step, compiled (numba) or interpreted (the same bits).

    Compiled imports numba and loads the cached machine code (over a second at start-up,
    then about ten times faster a sample): for lockstep runs. Interpreted runs a copy of
    the integrator module executed without numba: for a realtime engine, whose 0.4 ms a
    sample is nothing beside its period.
    """
    if compiled:
        from diesel_ros.engine import integrator  # numba loads on first use, not on import

        return integrator.rk4_sample
    global _INTERPRETED_RK4
    if _INTERPRETED_RK4 is None:
        spec = importlib.util.find_spec("diesel_ros.engine.integrator")
        assert spec is not None and spec.loader is not None
        module = importlib.util.module_from_spec(spec)
        module._INTERPRETED = True  # type: ignore[attr-defined]  # read by its _compiler()
        spec.loader.exec_module(module)
        _INTERPRETED_RK4 = module.rk4_sample
    return _INTERPRETED_RK4


_INTERPRETED_RK4: Callable[..., tuple[float, float, float, float]] | None = None
