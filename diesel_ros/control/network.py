"""The controller network NN_U of eq. (23): one tanh hidden layer, a linear output.

The learning law (eq. (21)) needs dU/dW at every sample, so the gradient is written out
by hand (docs/BENCHMARKS.md: numpy analytic 46 us against 167 us for torch autograd) and comes
from the same pass as the output. The weights live in one flat vector ``w`` so the law
reads as in the paper, ``W^t = W^{t-1} - P_t (...)``; the layer matrices are views into it.

Signals enter and leave in engineering units; the network itself sees normalised values
``(x - centre) / scale`` so that P0 = p0 * I means the same for every weight.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from diesel_ros.fixed_order import gram, solve

from .errors import ControlConfigError

#: Names of the five inputs of eq. (23), in order.
INPUT_NAMES: tuple[str, ...] = (
    "speed_ref_next",  # R_ref(k+1), rpm
    "speed",  # R(k), rpm
    "speed_prev",  # R(k-1), rpm
    "opacity_ref_ahead",  # Op_ref(k+d), %
    "opacity_predicted",  # Op_hat(k+d-1), %
)

#: ``inputs="extended"``: eq. (23)'s five, then what the model state of the NMPC holds
#: beyond them: the air path (airflow(k), intake pressure P(k)) and the last command.
EXTENDED_INPUT_NAMES: tuple[str, ...] = (
    *INPUT_NAMES,
    "airflow",  # airflow(k), kg/s
    "intake_pressure",  # P(k), kPa
    "pump_prev",  # T(k-1)
)

#: input set name -> input names
INPUT_SETS: dict[str, tuple[str, ...]] = {"paper": INPUT_NAMES, "extended": EXTENDED_INPUT_NAMES}


@dataclass(frozen=True)
class NetworkConfig:
    """Shape, scaling and initial behaviour of NN_U.

    The initial weights are drawn from ``seed`` and then the output layer is fitted by
    least squares so that, over the normalised input box [-1.5, 1.5]^5, the network
    approximates the simple law ``T = init_command + init_gain * (R_ref(k+1) - R(k)) /
    speed_scale + init_feedforward * (R_ref(k+1) - speed_centre) / speed_scale``: a
    proportional governor around a sensible pump position. A network that starts near a
    stabilising command keeps the plant in the region where the direct model's Jacobian
    is meaningful while the learning law takes over; random output weights would start
    the engine on a random pump position.
    """

    hidden: int = 10  #: tanh units in the hidden layer
    speed_centre: float = 1500.0  #: rpm subtracted from every speed input
    speed_scale: float = 500.0  #: rpm per normalised unit
    opacity_centre: float = 0.0  #: % subtracted from the opacity inputs
    opacity_scale: float = 10.0  #: % per normalised unit
    init_command: float = 0.3  #: pump position the network starts near
    init_gain: float = 0.5  #: pump position per normalised speed error, initial law
    init_feedforward: float = 0.2  #: pump position per normalised reference, initial law
    init_weight_scale: float = 1.0  #: std of the hidden weights times sqrt(n_inputs)
    seed: int = 0
    #: "paper": the five inputs of eq. (23); "extended": those and airflow, P, T(k-1)
    inputs: str = "paper"
    airflow_centre: float = 0.17  #: kg/s subtracted from airflow (extended inputs)
    airflow_scale: float = 0.1  #: kg/s per normalised unit
    pressure_centre: float = 180.0  #: kPa subtracted from the intake pressure
    pressure_scale: float = 60.0  #: kPa per normalised unit
    pump_centre: float = 0.4  #: subtracted from T(k-1)
    pump_scale: float = 0.3  #: per normalised unit
    #: a in [0, 1): NN_U reads the opacity prediction smoothed, x(k) = (1 - a) Op_hat(k+d-1)
    #: + a x(k-1) (x(0) = Op_hat(0)); 0 is eq. (23)'s Op_hat(k+d-1) itself. Why: Op_hat
    #: depends on T(k-1), so a network that reacts to it closes a loop T(k-1) -> Op_hat
    #: -> T(k) whose gain the one-sample learning law never sees; on the engines here it
    #: reaches -1 at a tip-in and the command alternates sample by sample
    #: (docs/COMPARE.md). Smoothing lowers that loop's gain at the alternation most.
    opacity_smoothing: float = 0.65

    def __post_init__(self) -> None:
        if not isinstance(self.hidden, int) or self.hidden < 1:
            raise ControlConfigError(f"hidden must be a positive int, got {self.hidden!r}")
        if self.inputs not in INPUT_SETS:
            raise ControlConfigError(
                f"inputs must be one of {sorted(INPUT_SETS)}, got {self.inputs!r}")
        for name in ("speed_scale", "opacity_scale", "init_weight_scale", "airflow_scale",
                     "pressure_scale", "pump_scale"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise ControlConfigError(f"{name} must be finite and > 0, got {value!r}")
        if not (np.isfinite(self.opacity_smoothing) and 0.0 <= self.opacity_smoothing < 1.0):
            raise ControlConfigError(
                f"opacity_smoothing must be in [0, 1), got {self.opacity_smoothing!r}")
        for name in ("speed_centre", "opacity_centre", "init_command", "init_gain",
                     "init_feedforward", "airflow_centre", "pressure_centre", "pump_centre"):
            if not np.isfinite(getattr(self, name)):
                raise ControlConfigError(f"{name} must be finite, got {getattr(self, name)!r}")


class ControllerNetwork:
    """NN_U: 5 (or 8) inputs -> ``hidden`` tanh units -> 1 linear output (the pump position).

    ``w`` layout: W1 (hidden x n_inputs, row-major), b1 (hidden), w2 (hidden), b2 (1); for
    10 hidden units and the paper's inputs that is 71 weights, the size
    docs/BENCHMARKS.md timed (101 with the extended inputs).

    Args:
        config: shape, scaling and initial law (default: :class:`NetworkConfig`).
        w: the weights to start from (default: drawn and fitted as the config says).
    """

    n_inputs = len(INPUT_NAMES)  #: of the paper's input set; instances set their own

    def __init__(self, config: NetworkConfig | None = None, w: np.ndarray | None = None):
        self.config = config or NetworkConfig()
        c = self.config
        self.input_names = INPUT_SETS[c.inputs]
        self.n_inputs = len(self.input_names)
        self.n_weights = self.weight_count(c.hidden, self.n_inputs)
        centre = [c.speed_centre] * 3 + [c.opacity_centre] * 2
        scale = [c.speed_scale] * 3 + [c.opacity_scale] * 2
        if c.inputs == "extended":
            centre += [c.airflow_centre, c.pressure_centre, c.pump_centre]
            scale += [c.airflow_scale, c.pressure_scale, c.pump_scale]
        self._centre = np.array(centre)
        self._inv_scale = 1.0 / np.array(scale)
        self.w = np.empty(self.n_weights)
        if w is None:
            self._initialise()
        else:
            self.set_weights(w)
        self._grad = np.empty(self.n_weights)
        # views into w and the gradient buffer, made once (w is only ever updated in place)
        self._W1, self._b1, self._w2, self._b2 = self._views(self.w)
        self._gW1, self._gb1, self._gw2, self._gb2 = self._views(self._grad)

    @classmethod
    def weight_count(cls, hidden: int, n_inputs: int | None = None) -> int:
        """Length of ``w`` for ``hidden`` units: W1, b1, w2 and b2 (what a file must hold)."""
        n = cls.n_inputs if n_inputs is None else n_inputs
        return hidden * n + 2 * hidden + 1

    # -- weights ---------------------------------------------------------------------
    def _views(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        h, n = self.config.hidden, self.n_inputs
        i1, i2, i3 = h * n, h * n + h, h * n + 2 * h
        return w[:i1].reshape(h, n), w[i1:i2], w[i2:i3], w[i3:]

    def set_weights(self, w: np.ndarray) -> None:
        """Copy ``w`` into the network (shape and finiteness checked)."""
        w = np.asarray(w, dtype=float)
        if w.shape != (self.n_weights,):
            raise ControlConfigError(f"expected {self.n_weights} weights, got shape {w.shape}")
        if not np.all(np.isfinite(w)):
            raise ControlConfigError("controller weights must be finite")
        self.w[:] = w

    def _initialise(self) -> None:
        c = self.config
        rng = np.random.default_rng(c.seed)
        W1, b1, w2, b2 = self._views(self.w)
        W1[:] = rng.normal(0.0, c.init_weight_scale / np.sqrt(self.n_inputs), W1.shape)
        b1[:] = rng.normal(0.0, 0.5, b1.shape)
        # Two units see the directions of the initial law (speed error, reference), in
        # their near-linear range, so the least-squares fit below can represent it.
        W1[0] = 0.0
        W1[0, 0], W1[0, 1], b1[0] = 0.3, -0.3, 0.0
        if self.config.hidden > 1:
            W1[1] = 0.0
            W1[1, 0], b1[1] = 0.3, 0.0
        # Fit the output layer to the initial law on samples of the normalised input box.
        x = rng.uniform(-1.5, 1.5, (400, self.n_inputs))
        target = c.init_command + c.init_gain * (x[:, 0] - x[:, 1]) + c.init_feedforward * x[:, 0]
        feats = np.hstack([np.tanh(np.einsum("ij,kj->ik", x, W1) + b1), np.ones((len(x), 1))])
        # In a fixed order, not BLAS: the initial weights, and so every run that learns
        # from them, are the same bits whatever kernel OpenBLAS picks (fixed_order.py).
        normal, rhs = gram(feats, target)
        sol = solve(normal + 1e-3 * np.eye(feats.shape[1]), rhs)
        w2[:] = sol[:-1]
        b2[:] = sol[-1]

    @property
    def scaling(self) -> tuple[np.ndarray, np.ndarray]:
        """(centre, 1 / scale) of the inputs: x = (inputs - centre) * (1 / scale).

        The arrays themselves, for the compiled step (:mod:`.kernels`): do not modify.
        """
        return self._centre, self._inv_scale

    # -- evaluation ------------------------------------------------------------------
    def normalise(self, inputs: Sequence[float] | np.ndarray) -> np.ndarray:
        """Engineering-unit inputs (order of :data:`INPUT_NAMES`) -> network inputs."""
        x: np.ndarray = (np.asarray(inputs, dtype=float) - self._centre) * self._inv_scale
        return x

    def output(self, inputs: Sequence[float] | np.ndarray) -> float:
        """Unsaturated network output for engineering-unit ``inputs``."""
        x = self.normalise(inputs)
        hid = np.tanh(np.einsum("ij,j->i", self._W1, x) + self._b1)
        return float(np.einsum("i,i->", self._w2, hid) + self._b2[0])

    def output_and_gradient(self, inputs: Sequence[float] | np.ndarray) -> tuple[float, np.ndarray]:
        """Unsaturated output U and dU/dw (a fresh array, layout of ``w``).

        dU/dW1 = (w2 * (1 - h^2)) x^T, dU/db1 = w2 * (1 - h^2), dU/dw2 = h, dU/db2 = 1.
        The products are numpy's own (einsum), not BLAS: the command then does not depend
        on the OpenBLAS kernel the CPU selects.
        """
        x = (np.array(inputs, dtype=float) - self._centre) * self._inv_scale
        hid = np.tanh(np.einsum("ij,j->i", self._W1, x) + self._b1)
        gb1 = self._gb1
        np.multiply(self._w2, 1.0 - hid * hid, out=gb1)
        np.outer(gb1, x, out=self._gW1)
        self._gw2[:] = hid
        self._gb2[0] = 1.0
        return float(np.einsum("i,i->", self._w2, hid) + self._b2[0]), self._grad.copy()

    def input_sensitivity(self, grad: np.ndarray, j: int) -> float:
        """dU/d(input j) in engineering units, from ``grad`` = dU/dw at the same inputs.

        dU/db1 = w2 (1 - h^2) is the back-propagated signal of the hidden layer, so
        dU/dx_j = sum_i dU/db1_i W1[i, j], divided by input j's scale (the recurrent
        gradient of :mod:`.recurrence` needs j = 4, the opacity input).
        """
        h, n = self.config.hidden, self.n_inputs
        gb1 = grad[h * n:h * n + h]
        return float(np.einsum("i,i->", gb1, self._W1[:, j])) * float(self._inv_scale[j])
