"""The neural controller of paper section 3.2: NN_U (eq. (23)) learning online by eq. (21).

Timing at sample k (the nodes rely on it). The controller receives the measured R(k),
Op(k), airflow(k) (and P(k) when the model reads it); it knows the commands it sent.

(a) Learning, for the previous command T(k-1):
    e_y = R_ref(k) - R(k)                      Psi_y = -dR(k)/dT(k-1) * dU(k-1)/dW
    e_z = Op_ref(k+d-1) - Op_hat(k+d-1)        Psi_z = -dOp_hat(k+d-1)/dT(k-1) * dU(k-1)/dW
    with Op_hat(k+d-1) predicted by the direct model from the last measured opacity (it
    depends on nothing later than T(k-1), because of the delay d) and both Jacobians
    from the direct model (eq. (19)). Then eq. (21) with eta_y = 1, eta_z = eta_Op: this
    is the newest term of criterion (22). Errors are normalised by the network's speed
    and opacity scales, so eta_Op weighs one opacity scale against one speed scale.
(b) Command: T(k) = NN_U(R_ref(k+1), R(k), R(k-1), Op_ref(k+d), Op_hat(k+d-1)), eq. (23),
    saturated to [pump_min, pump_max]; T(k) is held over [k, k+1]. With
    ``network.inputs == "extended"`` NN_U also reads airflow(k), P(k) and T(k-1). With
    ``network.opacity_smoothing`` a > 0 the fifth input is Op_hat smoothed,
    x(k) = (1 - a) Op_hat(k+d-1) + a x(k-1), and (a)'s opacity error and Jacobian are
    those of x(k): e_z = Op_ref(k+d-1) - x(k), dx(k)/dT(k-1) = (1 - a) dOp_hat/dT(k-1)
    (:meth:`NeuralController._smoothed_opacity`).

P, the inverse Hessian of eq. (21), is held as its square-root factor S (P = S S^T, see
:mod:`.learning`); ``P`` and ``factor`` give copies.

Saturation, handled like the baseline's conditional integration. The plant saw the
clipped T(k-1), whose true derivative beyond the limits is zero; taking dU/dW = 0 there
would freeze W and P for good once the network sits beyond a limit (seen on the engine:
T stuck at 0 with the engine at idle). So the update of a saturated command is computed
with the unsaturated dU/dW and kept only if it moves the network output back toward the
pump range (g . (W^k - W^{k-1}) < 0 above the upper limit, > 0 below the lower one);
otherwise W and P are left as they were. Updates that would push further out, which the
plant cannot feel, are refused: the learning analogue of anti-windup.

dU(k-1)/dW is the gradient computed with the command itself, at the weights W^{k-1} the
update starts from, as eq. (21) requires; it treats the network inputs (measurements) as
independent of W, the usual specialized-training approximation (eq. (19)). With the robust
law and ``learning.recurrent_cap`` > 0 (the default) the gradient kept is instead
G(k-1) = dT(k-1)/dW, which also follows W through NN_U's own opacity input (that input
follows T(k-2) through Op_hat): :mod:`.recurrence`. Psi_y, Psi_z above then use G(k-1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, NamedTuple

import numpy as np

from diesel_ros.fixed_order import dot

from .direct_model import DirectModel
from .errors import ControlConfigError, ControlInputError
from .history import SIGNALS, SignalHistory
from .kernels import (
    COMPILED,
    INSTALLED,
    NOT_FINITE,
    frobenius2,
    law_vector,
    learn_and_command,
)
from .kernels_model import (
    C_EXCESS,
    C_EXTENDED,
    C_INIT_COMMAND,
    C_INV_OPACITY,
    C_INV_SPEED,
    C_OPACITY_SMOOTHING,
    C_PRESSURE_CENTRE,
    C_PUMP_MAX,
    C_PUMP_MIN,
    I_DELAY,
    I_HIDDEN,
    N_CONSTS,
    OUT_OF_ORDER,
    ModelPack,
    RingHistory,
    SampleArena,
    pack_direct_model,
    sample_kernel,
)
from .learning import (
    LearningConfig,
    factor_from_p,
    initial_factor,
    p_from_factor,
    update_eq21_along,
)
from .network import ControllerNetwork, NetworkConfig
from .recurrence import carry_opacity_path, total_gradient


@dataclass(frozen=True)
class ReferenceWindow:
    """The references sample k needs: R_ref(k), R_ref(k+1), Op_ref(k+d-1), Op_ref(k+d).

    From the ``reference`` node, which publishes R_ref(k+1) and Op_ref(k+d) when sample
    k starts: ``speed_next``/``opacity_next`` are this sample's messages and
    ``speed``/``opacity`` the previous sample's.
    """

    speed: float  #: R_ref(k), rpm: the target R(k) is judged against
    speed_next: float  #: R_ref(k+1), rpm: the target T(k) aims at
    opacity: float  #: Op_ref(k+d-1), %: the constraint Op_hat(k+d-1) is judged against
    opacity_next: float  #: Op_ref(k+d), %: the constraint T(k) aims at

    @classmethod
    def from_profile(cls, profile: Any, k: int, delay: int) -> ReferenceWindow:
        """Read the window from anything with ``speed(k)`` and ``opacity(k)``."""
        return cls(
            float(profile.speed(k)),
            float(profile.speed(k + 1)),
            float(profile.opacity(k + delay - 1)),
            float(profile.opacity(k + delay)),
        )


@dataclass(frozen=True)
class ControllerConfig:
    """Everything that defines a NeuralController apart from its learned state."""

    network: NetworkConfig = field(default_factory=NetworkConfig)
    learning: LearningConfig = field(default_factory=LearningConfig)
    eta_op: float = 0.0  #: eta_Op of criterion (22), settable live
    pump_min: float = 0.0  #: lower pump position limit
    pump_max: float = 1.0  #: upper pump position limit
    learning_enabled: bool = True
    #: "two_sided": e_z = Op_ref - Op_hat as in (22); "excess": e_z = min(0, Op_ref - Op_hat),
    #: only opacity above the constraint is penalised (Op_ref then acts as a true limit).
    opacity_penalty: str = "two_sided"

    def __post_init__(self) -> None:
        _check_eta(self.eta_op)
        if self.opacity_penalty not in ("two_sided", "excess"):
            raise ControlConfigError(
                f"opacity_penalty must be 'two_sided' or 'excess', got {self.opacity_penalty!r}"
            )
        if not (0.0 <= self.pump_min < self.pump_max <= 1.0):
            raise ControlConfigError(
                f"need 0 <= pump_min < pump_max <= 1, got {self.pump_min}, {self.pump_max}"
            )


def _check_eta(eta: float) -> float:
    if isinstance(eta, bool) or not isinstance(eta, int | float) or not math.isfinite(eta) \
            or eta < 0:
        raise ControlConfigError(f"eta_op must be a finite number >= 0, got {eta!r}")
    return float(eta)


def _finite(v: Any) -> bool:
    try:
        return math.isfinite(v) and not isinstance(v, bool)
    except TypeError:
        return False


@dataclass(slots=True)
class StepDiagnostics:
    """What one sample did; e_* are normalised (divided by the network's scales).

    A plain record (not frozen: a frozen dataclass costs microseconds per sample on the
    hot path); treat it as read-only.
    """

    k: int  #: sample number since reset
    command: float  #: T(k), saturated
    command_unsaturated: float  #: network output before the pump limits
    saturated: bool
    updated: bool  #: whether eq. (21) changed the weights at this sample
    speed_error_sq: float  #: e_y^2 (eta_y = 1)
    opacity_error_sq_weighted: float  #: eta_Op e_z^2
    speed_sensitivity: float  #: dR(k)/dT(k-1), rpm per unit T
    opacity_predicted: float  #: Op_hat(k+d-1), %
    opacity_sensitivity: float  #: dOp_hat(k+d-1)/dT(k-1), % per unit T
    update_norm: float  #: ||W^k - W^{k-1}||
    trace_p: float  #: trace(P) after the update
    skipped_updates: int  #: non-finite updates refused since construction
    model_faults: int  #: non-finite direct-model answers replaced since construction


class NeuralController:
    """NN_U, its P matrix, the direct model and the signal histories; see module doc.

    Args:
        direct_model: supplies the Jacobians and the opacity prediction (eq. (19)).
        config: network, learning law, eta_Op, pump limits (default: the defaults).
        weights: initial W (default: the network's seeded initial law).
        P: initial P (default: P0 = p0 I); a finite symmetric positive semi-definite
            n x n matrix. It is factored once (P = S S^T) and only the factor is updated
            (:mod:`.learning`).
        S: initial factor of P instead of P itself (what a saved controller holds).
    """

    def __init__(
        self,
        direct_model: DirectModel,
        config: ControllerConfig | None = None,
        *,
        weights: np.ndarray | None = None,
        P: np.ndarray | None = None,
        S: np.ndarray | None = None,
    ):
        self.config = config or ControllerConfig()
        self.model = direct_model
        self.delay = int(direct_model.delay)
        self.net = ControllerNetwork(self.config.network, weights)
        n = self.net.n_weights
        if P is not None and S is not None:
            raise ControlConfigError("give P or its factor S, not both")
        if S is not None:
            S = np.array(S, dtype=float, order="C")
            if S.shape != (n, n) or not np.all(np.isfinite(S)):
                raise ControlConfigError(f"S must be a finite {n}x{n} matrix")
            self._S = S
        elif P is not None:
            P = np.array(P, dtype=float)
            if P.shape != (n, n) or not np.all(np.isfinite(P)):
                raise ControlConfigError(f"P must be a finite {n}x{n} matrix")
            self._S = factor_from_p(P)
        else:
            self._S = initial_factor(n, self.config.learning)
        self._eta_op = self.config.eta_op
        self.learning = self.config.learning_enabled
        self._required = frozenset(getattr(direct_model, "required_signals", ()))
        self._inv_speed = 1.0 / self.config.network.speed_scale
        self._inv_opacity = 1.0 / self.config.network.opacity_scale
        self._excess_only = self.config.opacity_penalty == "excess"
        self._extended = self.config.network.inputs == "extended"
        self._init_command = self.config.network.init_command
        self._smoothing = self.config.network.opacity_smoothing
        self._recurrent_cap = self.config.learning.recurrence_cap
        self._trace_p = float(np.einsum("ij,ij->", self._S, self._S))
        self.skipped_updates = 0
        self.model_faults = 0
        self.last_diagnostics: StepDiagnostics | None = None
        self._setup_kernels()
        self.reset()

    # -- live settings -------------------------------------------------------------------
    @property
    def eta_op(self) -> float:
        """eta_Op of criterion (22); may be changed between samples."""
        return self._eta_op

    @eta_op.setter
    def eta_op(self, value: float) -> None:
        self._eta_op = _check_eta(value)

    @property
    def P(self) -> np.ndarray:
        """A copy of P = S S^T, the inverse Hessian of eq. (21) (symmetric by construction)."""
        return p_from_factor(self._S)

    @property
    def factor(self) -> np.ndarray:
        """A copy of S, the square-root factor the learning law updates (P = S S^T)."""
        return self._S.copy()

    @property
    def weights(self) -> np.ndarray:
        """A copy of the flat weight vector W."""
        return self.net.w.copy()

    @property
    def history(self) -> SignalHistory:
        """What the controller knows at the current sample (measurements, past commands).

        The live object, for diagnostics and tests: read it, do not push to it.
        """
        return self._history

    def reset(self) -> None:
        """Start a new run: forget the histories, keep the learned weights and P."""
        self._history.clear()
        self._k = 0
        self._grad_prev[:] = 0.0  # in place: it lives in the kernels' arena
        #: U(k-1) - T(k-1): > 0 / < 0 when T(k-1) was clipped at the upper / lower limit
        self._sat_prev = 0.0

    def snapshot_config(self) -> ControllerConfig:
        """The configuration with the live eta_Op and learning switch."""
        return replace(self.config, eta_op=self._eta_op, learning_enabled=self.learning)

    # -- one sample ----------------------------------------------------------------------
    def step(
        self,
        speed: float,
        airflow: float,
        opacity: float,
        refs: ReferenceWindow,
        intake_pressure: float | None = None,
    ) -> tuple[float, StepDiagnostics]:
        """Learn from T(k-1) (part (a) of the module docstring), then command T(k) (b).

        Args:
            speed: R(k), rpm.
            airflow: airflow(k), kg/s.
            opacity: Op(k), %.
            refs: the references of this sample.
            intake_pressure: P(k), kPa; needed when the direct model reads it.

        Returns:
            T(k), saturated to the pump limits, and what the sample did.

        Raises:
            ControlInputError: a measurement or reference is not a finite number, or
                the model needs intake_pressure and none was given; nothing changed.
        """
        self._check_inputs(speed, airflow, opacity, refs, intake_pressure)
        if self.compiled:
            if self._pack is not None:
                return self._step_fused(speed, airflow, opacity, refs, intake_pressure)
            return self._step_compiled(speed, airflow, opacity, refs, intake_pressure)
        k = self._k
        self._record(k, speed, airflow, opacity, intake_pressure)
        op_hat, d_op = float(opacity), 0.0
        if k > 0:
            op_hat, d_op = self._predicted_opacity(opacity)
        x_op, d_x = self._opacity_input(k, op_hat, d_op)
        learned = _NOT_LEARNED
        if k > 0 and self.learning:
            learned = self._learn(speed, x_op, d_x, refs)
        command, u_raw, saturated = self._command(k, speed, x_op, d_x, refs)
        self._k = k + 1
        diag = StepDiagnostics(
            k, command, u_raw, saturated, learned.updated, learned.speed_error_sq,
            learned.opacity_error_sq_weighted, learned.speed_sensitivity, op_hat, d_op,
            learned.update_norm, self._trace_p, self.skipped_updates, self.model_faults,
        )
        self.last_diagnostics = diag
        return command, diag

    def _setup_kernels(self) -> None:
        """What the compiled step needs, allocated once (:mod:`.kernels`, :mod:`.kernels_model`).

        ``compiled`` (True where numba is at hand and ``DIESEL_ROS_JIT`` is not 0) picks
        the compiled step; False runs the numpy reference (:func:`.update_eq21_along`,
        :meth:`.ControllerNetwork.output_and_gradient`, the direct model's own methods).
        Both give the same commands to round-off (test_control_kernels.py); it may be
        switched between samples.

        Every array of a sample but NN_U's weights lives in one :class:`SampleArena`
        (the fused kernel takes three arrays, not thirty): the history, the packed
        direct model, S and its spare, dU/dW, the scratch. Both routes update these
        arrays in place, never rebind them, so the kernel always reads the live ones.
        """
        n, n_in = self.net.n_weights, self.net.n_inputs
        self.compiled: bool = COMPILED
        self._pack = pack = pack_direct_model(self.model)
        depth = int(self.model.history_depth) + 2
        arena = SampleArena(_arena_shapes(pack, depth, n, n_in))
        self._floats, self._ints = arena.floats, arena.ints
        self._history: SignalHistory = RingHistory(
            depth, storage=(arena.view("values"), arena.view("ring")))
        S_pair = arena.view("S")
        S_pair[0] = self._S
        # S_t goes to the spare; the two are swapped (with _slot) when it is installed
        self._S, self._S_spare, self._slot = S_pair[0], S_pair[1], 0
        self._grad_prev = arena.view("grad")  # dU(k-1)/dW, or G(k-1) (.recurrence)
        self._gx = arena.view("recur")  # Gx(k-1) = dx(k-1)/dW (.recurrence)
        self._work = arena.view("work")
        self._out = arena.view("out")
        self._law = arena.view("law")
        self._law[:] = law_vector(self.config.learning)
        self._rawx = arena.view("rawx")  # NN_U's inputs: raw, normalised
        self._raw, self._x = self._rawx[0], self._rawx[1]
        c = self.config.network
        self._consts = arena.view("consts")
        self._consts[[C_INV_SPEED, C_INV_OPACITY, C_EXCESS, C_EXTENDED, C_INIT_COMMAND,
                      C_PRESSURE_CENTRE, C_PUMP_MIN, C_PUMP_MAX, C_OPACITY_SMOOTHING]] = (
            self._inv_speed, self._inv_opacity, float(self._excess_only),
            float(self._extended), c.init_command, c.pressure_centre,
            self.config.pump_min, self.config.pump_max, c.opacity_smoothing)
        self._centre, self._inv_scale = arena.view("centre"), arena.view("inv_scale")
        self._centre[:], self._inv_scale[:] = self.net.scaling
        self._hidden = self.config.network.hidden
        self._ints[I_HIDDEN] = self._hidden
        if pack is not None:
            for name in ("A", "b", "v", "alin", "c", "sizes", "plans", "horizon"):
                arena.view(name)[...] = getattr(pack, name)
            self._ints[I_DELAY] = pack.delay
        if self.compiled:  # the trace as the kernel sums it: a reloaded S gives the same bits
            self._trace_p = float(frobenius2(self._S))

    def _step_compiled(self, speed: float, airflow: float, opacity: float,
                       refs: ReferenceWindow,
                       intake_pressure: float | None) -> tuple[float, StepDiagnostics]:
        """:meth:`step` through the kernels for a direct model left in Python (no pack)."""
        k = self._k
        self._record(k, speed, airflow, opacity, intake_pressure)
        hist = self._history
        op_hat, d_op = float(opacity), 0.0
        if k > 0:
            op_hat, d_op = self._predicted_opacity(opacity)
        x_op, d_x = self._opacity_input(k, op_hat, d_op)  # raw[4]
        learn = self.learning and k > 0
        d_speed = e_y = e_z = c_y = c_z = 0.0
        if learn:
            d_speed, e_y, c_y, e_z, c_z = self._learning_signals(speed, x_op, d_x, refs)
        raw = self._raw
        raw[0], raw[1], raw[2] = refs.speed_next, speed, hist.value("speed", k - 1)
        raw[3] = refs.opacity_next
        if self._extended:
            raw[5], raw[6] = hist.value("airflow", k), self._pressure(k)
            raw[7] = hist.value("pump_position", k - 1) if k > 0 else self._init_command
        status, u_raw = learn_and_command(
            bool(learn), self.net.w, self._S, self._S_spare, self._grad_prev, self._work,
            float(e_y), float(c_y), float(e_z), float(c_z), self._eta_op, self._law,
            self._sat_prev, self._out, self._hidden, raw, self._centre, self._inv_scale,
            self._x, self._gx, float(d_x), float(self._smoothing), k == 0)
        cfg = self.config
        command = min(max(u_raw, cfg.pump_min), cfg.pump_max)
        hist.push("pump_position", k, command)
        return self._close_sample(k, status, u_raw, command, e_y, e_z, d_speed, op_hat, d_op)

    def _close_sample(self, k: int, status: int, u_raw: float, command: float, e_y: float,
                      e_z: float, d_speed: float, op_hat: float,
                      d_op: float) -> tuple[float, StepDiagnostics]:
        """The end of a compiled sample, once its kernel has answered.

        Installs the new factor (swapped with the spare, not copied), counts refusals,
        keeps the saturation side for the next sample's rule, and advances k.
        """
        update_norm, updated = 0.0, False
        if status == INSTALLED:
            self._S, self._S_spare, self._slot = self._S_spare, self._S, 1 - self._slot
            self._trace_p = float(self._out[0])
            update_norm, updated = float(self._out[1]), True
        elif status == NOT_FINITE:
            self.skipped_updates += 1
        saturated = command != u_raw
        self._sat_prev = u_raw - command if saturated else 0.0
        self._k = k + 1
        diag = StepDiagnostics(
            k, command, u_raw, saturated, updated, e_y * e_y, self._eta_op * e_z * e_z,
            d_speed, op_hat, d_op, update_norm, self._trace_p, self.skipped_updates,
            self.model_faults)
        self.last_diagnostics = diag
        return command, diag

    def _learning_signals(self, speed: float, x_op: float, d_x: float,
                          refs: ReferenceWindow) -> tuple[float, float, float, float, float]:
        """(dR/dT(k-1), e_y, c_y, e_z, c_z): eq. (21)'s errors and sensitivities of sample k.

        ``x_op``, ``d_x``: x(k) and dx(k)/dT(k-1) (:meth:`_opacity_input`). One place for
        both routes (:meth:`_learn`, the numpy reference, and the compiled step whose direct
        model is not packed), so they cannot drift apart.
        """
        d_speed = float(self.model.speed_sensitivity(self._history))
        if not math.isfinite(d_speed):
            self.model_faults += 1
            d_speed = 0.0
        e_y = (refs.speed - speed) * self._inv_speed
        e_z = (refs.opacity - x_op) * self._inv_opacity
        if self._excess_only and e_z > 0.0:
            e_z = 0.0
        return d_speed, e_y, -d_speed * self._inv_speed, e_z, -d_x * self._inv_opacity

    def _step_fused(self, speed: float, airflow: float, opacity: float,
                    refs: ReferenceWindow,
                    intake_pressure: float | None) -> tuple[float, StepDiagnostics]:
        """The whole sample in :func:`.kernels_model.sample_kernel` (a packed direct model)."""
        k = self._k
        # every scalar as the type the kernel was compiled for: an int where a float is
        # expected would compile a second signature, seconds, in the middle of a run
        status, u_raw, command, op_hat, d_op, d_speed, e_y, e_z, faults = sample_kernel(
            self._floats, self._ints, self.net.w, k, float(speed), float(airflow),
            float(opacity), 0.0 if intake_pressure is None else float(intake_pressure),
            intake_pressure is not None, bool(self.learning) and k > 0, float(refs.speed),
            float(refs.speed_next), float(refs.opacity), float(refs.opacity_next),
            self._eta_op, self._sat_prev, self._slot)
        if status == OUT_OF_ORDER:
            raise ValueError(f"sample {k}: the history's newest samples are not {k - 1}")
        if faults:
            self.model_faults += faults
        return self._close_sample(k, status, u_raw, command, e_y, e_z, d_speed, op_hat, d_op)

    def _check_inputs(self, speed: float, airflow: float, opacity: float,
                      refs: ReferenceWindow, intake_pressure: float | None) -> None:
        """Refuse a sample before any state changes (one chain of tests: the hot path)."""
        try:
            ok = (math.isfinite(speed) and math.isfinite(airflow) and math.isfinite(opacity)
                  and math.isfinite(refs.speed) and math.isfinite(refs.speed_next)
                  and math.isfinite(refs.opacity) and math.isfinite(refs.opacity_next)
                  and (intake_pressure is None or math.isfinite(intake_pressure)))
        except TypeError:
            ok = False
        if not ok:
            self._raise_bad_input(speed, airflow, opacity, refs, intake_pressure)
        if intake_pressure is None and "intake_pressure" in self._required:
            raise ControlInputError("the direct model reads intake_pressure: pass it to step()")

    def _record(self, k: int, speed: float, airflow: float, opacity: float,
                intake_pressure: float | None) -> None:
        """Push the measurements of sample k."""
        hist = self._history
        hist.push("speed", k, speed)
        hist.push("airflow", k, airflow)
        hist.push("opacity", k, opacity)
        if intake_pressure is not None:
            hist.push("intake_pressure", k, intake_pressure)

    def _predicted_opacity(self, opacity: float) -> tuple[float, float]:
        """Op_hat(k+d-1) and dOp_hat(k+d-1)/dT(k-1); the measurement if the model fails."""
        op_hat, d_op = self.model.predict_opacity(self._history)
        if not (math.isfinite(op_hat) and math.isfinite(d_op)):
            self.model_faults += 1
            return float(opacity), 0.0
        return op_hat, d_op

    def _learn(self, speed: float, x_op: float, d_x: float,
               refs: ReferenceWindow) -> _Learning:
        """Part (a): eq. (21) for T(k-1), with the errors and Jacobians of sample k."""
        d_speed, e_y, c_y, e_z, c_z = self._learning_signals(speed, x_op, d_x, refs)
        g = self._grad_prev  # dU(k-1)/dW
        # Psi_y = c_y g with c_y = -dR(k)/dT(k-1); Psi_z = c_z g, c_z = -dOp_hat/dT(k-1)
        result = update_eq21_along(self.net.w, self._S, g, e_y, c_y, e_z, c_z, 1.0,
                                   self._eta_op, self.config.learning, self._sat_prev)
        update_norm, updated = self._apply(result, g)
        return _Learning(d_speed, e_y * e_y, self._eta_op * e_z * e_z, update_norm, updated)

    def _apply(self, result: tuple[np.ndarray, np.ndarray, float] | None,
               g: np.ndarray) -> tuple[float, bool]:
        """Install an eq. (21) update; returns ||W^k - W^{k-1}|| and whether it was kept.

        A non-finite update (None) is counted in ``skipped_updates``. After a saturated
        T(k-1) the update is kept only if it moves U(k-1) back toward the pump range
        (module docstring); a refused one is not counted.
        """
        if result is not None and self._sat_prev and \
                self._sat_prev * float(np.einsum("i,i->", g, result[0] - self.net.w)) >= 0.0:
            return 0.0, False
        if result is None:
            self.skipped_updates += 1
            return 0.0, False
        w_new, S_new, self._trace_p = result
        self._S[:] = S_new  # in place: S lives in the kernels' arena
        dw = w_new - self.net.w
        self.net.w[:] = w_new
        return math.sqrt(dot(dw, dw)), True

    def _command(self, k: int, speed: float, x_op: float, d_x: float,
                 refs: ReferenceWindow) -> tuple[float, float, bool]:
        """Part (b): T(k) = NN_U(...) of eq. (23), saturated; keeps dU(k)/dW for k+1.

        With the recurrent gradient (``learning.recurrent_cap`` > 0) what is kept is
        G(k) = dT(k)/dW through NN_U's opacity input (:mod:`.recurrence`).
        """
        hist = self._history
        cap = self._recurrent_cap
        if cap > 0.0:  # Gx(k) from G(k-1), before _grad_prev becomes dU(k)/dW
            carry_opacity_path(self._gx, self._grad_prev, d_x, self._smoothing, k == 0)
        x: tuple[float, ...] = (refs.speed_next, speed, hist.value("speed", k - 1),
                                refs.opacity_next, x_op)
        if self._extended:
            pump_prev = hist.value("pump_position", k - 1) if k > 0 else self._init_command
            x = (*x, hist.value("airflow", k), self._pressure(k), pump_prev)
        u_raw, grad = self.net.output_and_gradient(x)
        if cap > 0.0:
            total_gradient(grad, self._gx, self.net.input_sensitivity(grad, 4), cap)
        cfg = self.config
        command = min(max(u_raw, cfg.pump_min), cfg.pump_max)
        saturated = command != u_raw
        self._grad_prev[:] = grad  # in place: dU/dW lives in the kernels' arena
        self._sat_prev = u_raw - command if saturated else 0.0
        hist.push("pump_position", k, command)
        return command, u_raw, saturated

    def shadow_step(self, speed: float, airflow: float, opacity: float, refs: ReferenceWindow,
                    intake_pressure: float | None, applied: float) -> np.ndarray:
        """Record a sample another controller commanded: NN_U's inputs x(k), no learning.

        For imitation (:mod:`.imitation`): the measurements go into the histories as in
        :meth:`step`, but the command recorded as T(k) is ``applied`` (what the plant
        got), so Op_hat and T(k-1) at the next samples are the ones that controller
        caused. Returns the network's inputs in engineering units.
        """
        self._check_inputs(speed, airflow, opacity, refs, intake_pressure)
        if not (math.isfinite(applied) and self.config.pump_min <= applied
                <= self.config.pump_max):
            raise ControlInputError(f"applied command {applied!r} outside the pump range")
        k = self._k
        self._record(k, speed, airflow, opacity, intake_pressure)
        op_hat = float(opacity)
        if k > 0:
            op_hat, _ = self._predicted_opacity(opacity)
        hist = self._history
        x: list[float] = [refs.speed_next, speed, hist.value("speed", k - 1),
                          refs.opacity_next, self._opacity_input(k, op_hat, 0.0)[0]]
        if self._extended:
            pump_prev = hist.value("pump_position", k - 1) if k > 0 else self._init_command
            x += [hist.value("airflow", k), self._pressure(k), pump_prev]
        hist.push("pump_position", k, float(applied))
        self._k = k + 1
        return np.array(x)

    def _smoothed_opacity(self, k: int, op_hat: float, d_op: float) -> tuple[float, float]:
        """(x(k), dx(k)/dT(k-1)): Op_hat(k+d-1) smoothed by ``opacity_smoothing`` = a.

        x(k) = (1 - a) Op_hat(k+d-1) + a x(k-1), x(0) = Op_hat(0) (the measured opacity);
        only Op_hat(k+d-1) depends on T(k-1), so dx/dT(k-1) = (1 - a) dOp_hat/dT(k-1).
        NN_U reads x(k) and the opacity term of (22) is on x(k) (a = 0: Op_hat itself, the
        paper's). The state x(k-1) is ``_raw[4]``, the slot the compiled kernel keeps it in
        too (:func:`.kernels_model.sample_kernel`), so both routes, and a switch between
        them, read the same value; :meth:`_opacity_input` writes it, once per sample.
        """
        a = self._smoothing
        if k == 0 or a == 0.0:
            return op_hat, d_op
        return (1.0 - a) * op_hat + a * float(self._raw[4]), (1.0 - a) * d_op

    def _opacity_input(self, k: int, op_hat: float, d_op: float) -> tuple[float, float]:
        """(x(k), dx(k)/dT(k-1)) of :meth:`_smoothed_opacity`, x(k) written to ``_raw[4]``.

        Called once per sample, before anything reads x(k): the learning's error and
        Jacobian, NN_U's input and the recurrent gradient all take what it returns.
        """
        x, d_x = self._smoothed_opacity(k, op_hat, d_op)
        self._raw[4] = x
        return x, d_x

    def _pressure(self, k: int) -> float:
        """P(k) for the extended inputs; the network's centre when it was not measured."""
        hist = self._history
        if hist.has("intake_pressure") and hist.latest("intake_pressure") == k:
            return hist.value("intake_pressure", k)
        return self.config.network.pressure_centre

    @staticmethod
    def _raise_bad_input(speed: Any, airflow: Any, opacity: Any, refs: ReferenceWindow,
                         intake_pressure: Any) -> None:
        values = {"speed": speed, "airflow": airflow, "opacity": opacity,
                  "intake_pressure": 0.0 if intake_pressure is None else intake_pressure,
                  "reference speed": refs.speed, "reference speed_next": refs.speed_next,
                  "reference opacity": refs.opacity,
                  "reference opacity_next": refs.opacity_next}
        for name, v in values.items():
            if not _finite(v):
                raise ControlInputError(f"{name} is not a finite number: {v!r}")

    def control(self, k: int, output: Any, profile: Any) -> float:
        """Closed-loop form: one :class:`PlantOutput` and a profile in, T(k) out.

        ``k`` indexes the profile (the runner's sample number); the references are read
        ahead as the timing convention needs (R_ref(k+1), Op_ref(k+d-1), Op_ref(k+d)).

        Args:
            k: the profile's sample number.
            output: the plant's outputs at k (``speed``, ``airflow``, ``opacity``,
                ``intake_pressure``).
            profile: anything with ``speed(k)`` and ``opacity(k)``.

        Returns:
            T(k).
        """
        refs = ReferenceWindow.from_profile(profile, k, self.delay)
        command, _ = self.step(output.speed, output.airflow, output.opacity, refs,
                               output.intake_pressure)
        return command


def _arena_shapes(pack: ModelPack | None, depth: int, n: int,
                  n_inputs: int) -> dict[str, tuple[int, ...]]:
    """The shape of each :class:`SampleArena` field (the model's fields 1-sized unpacked)."""
    shapes: dict[str, tuple[int, ...]] = {
        "values": (len(SIGNALS), depth), "ring": (2, len(SIGNALS)), "consts": (N_CONSTS,),
        "law": (len(law_vector(LearningConfig())),), "S": (2, n, n), "grad": (n,),
        "work": (3, n), "out": (2,), "rawx": (2, n_inputs), "centre": (n_inputs,),
        "inv_scale": (n_inputs,), "recur": (n,)}
    model_fields = ("A", "b", "v", "alin", "c", "sizes", "plans", "horizon", "scratch",
                    "pred", "now")
    for name in model_fields:
        shapes[name] = getattr(pack, name).shape if pack is not None else \
            (1,) * _MODEL_FIELD_DIMS[name]
    return shapes


#: dimensions of the packed model's fields (for the stand-ins of an unpacked model)
_MODEL_FIELD_DIMS = {"A": 3, "b": 2, "v": 2, "alin": 2, "c": 1, "sizes": 2, "plans": 3,
                     "horizon": 3, "scratch": 2, "pred": 2, "now": 1}


class _Learning(NamedTuple):
    """What part (a) of a sample computed (zeros where it did not run)."""

    speed_sensitivity: float
    speed_error_sq: float
    opacity_error_sq_weighted: float
    update_norm: float
    updated: bool


_NOT_LEARNED = _Learning(0.0, 0.0, 0.0, 0.0, False)
