"""``controller`` node: the neural controller NN_U of eq. (23), learning online by eq. (21).

Per engine sample k it takes R(k), P(k), airflow(k), Op(k) and the reference previews
R_ref(k+1) (/reference/speed) and Op_ref(k+d) (/reference/opacity, published d samples
ahead), learns from the previous command through the Jacobians of the identified model,
and publishes T(k) on /engine/pump_position. ``eta_op`` and ``learning`` can be changed
live (``ros2 param set /controller eta_op 0.5``). Diagnostics go to /controller/*.

When engine samples stop (a cut link, a stopped engine) the controller holds: its last
command stands, nothing is learned. When they come back after more than
``stale_periods`` periods, the histories start over (the weights are kept), so the first
update after the gap never pairs a command with outputs from the other side of it.
"""

from __future__ import annotations

import sys
import time
from collections import deque
from pathlib import Path
from typing import Any

from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import Float64

from diesel_ros import topics
from diesel_ros.control import (
    ControlError,
    ControllerConfig,
    LearningConfig,
    NetworkConfig,
    NeuralController,
    NeuralDirectModel,
    ReferenceWindow,
    load_controller,
    save_controller,
)
from diesel_ros.nodes.gate import SampleGate
from diesel_ros.nodes.parameters import (
    ParameterError,
    declare_bool,
    declare_dataclass,
    declare_float,
    declare_int,
    declare_str,
    node_kwargs,
)
from diesel_ros.nodes.qos import SAMPLE_QOS
from diesel_ros.nodes.runtime import run_node

INPUTS = topics.MODEL_CONTROLLER_INPUTS
DIAGNOSTICS = ("speed_error_sq", "opacity_error_sq_weighted", "update_norm", "trace_p",
               "opacity_predicted", "command_unsaturated")


class ControllerNode(Node):
    """Wires a :class:`NeuralController` to the engine, reference and diagnostic topics."""

    def __init__(self, **kwargs: object) -> None:
        super().__init__("controller", **node_kwargs(kwargs))
        model_dir = declare_str(self, "model", "", "identified model directory (required)")
        weights = declare_str(self, "weights", "", "controller directory to start from")
        self.save_to = declare_str(self, "save_weights", "", "save weights here on exit")
        eta_op = declare_float(self, "eta_op", 0.2, 0.0, 1e6, "opacity weighting eta_Op")
        learning = declare_bool(self, "learning", True, "update the weights online")
        penalty = declare_str(self, "opacity_penalty", "two_sided",
                              "opacity term of (22): the paper's two-sided error or only the "
                              "excess over Op_ref", ("two_sided", "excess"))
        ts = declare_float(self, "sample_time", 0.1, 1e-4, 10.0, "engine sample period, s")
        stale = declare_int(self, "stale_periods", 10, 1, 10**6,
                              "inputs older than this many periods are stale")
        net = declare_dataclass(self, NetworkConfig, prefix="network.")
        law = declare_dataclass(self, LearningConfig, prefix="learning.")
        self.controller = _build(model_dir, weights, ControllerConfig(
            network=net, learning=law, eta_op=eta_op, learning_enabled=learning,
            opacity_penalty=penalty))
        self.pub = self.create_publisher(Float64, topics.PUMP_POSITION, SAMPLE_QOS)
        self.diag_pubs = {n: self.create_publisher(Float64, f"/controller/{n}", SAMPLE_QOS)
                          for n in DIAGNOSTICS}
        self.gate = SampleGate(self, INPUTS, self.on_sample)
        self.command = self.controller.config.network.init_command
        self.prev_refs: tuple[float, float] | None = None
        self.rejected = 0
        self.stale_events = 0
        self.gaps = 0  # times engine samples came back after a silence > max_age
        self._last_sample_at: float | None = None
        # e_y^2 + eta_Op e_z^2 of each sample (the newest term of criterion (22))
        self.criterion: deque[float] = deque(maxlen=1_000_000)
        self.max_age = stale * ts
        self.add_on_set_parameters_callback(self.on_set_parameters)
        self.create_timer(ts, self.check_stale, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(f"controller started: model {model_dir}, eta_op {eta_op}, "
                               f"d = {self.controller.delay}")

    def on_sample(self, v: dict[str, float], valid: bool) -> None:
        """Learn from the previous command, then answer engine sample k with T(k).

        The previous sample's previews are kept: they are R_ref(k) and Op_ref(k+d-1), the
        targets this sample's outputs are judged against (:class:`ReferenceWindow`). A
        rejected input (NaN, inf, or one the controller refuses) holds the last command,
        still published, so a lockstep engine never waits forever for this node.
        """
        self._after_gap()
        r_next, op_next = v[topics.REFERENCE_SPEED], v[topics.REFERENCE_OPACITY]
        r_now, op_now = self.prev_refs or (r_next, op_next)
        self.prev_refs = (r_next, op_next)
        if valid:
            try:
                self.command, diag = self.controller.step(
                    v[topics.SPEED], v[topics.AIRFLOW], v[topics.OPACITY],
                    ReferenceWindow(r_now, r_next, op_now, op_next), v[topics.INTAKE_PRESSURE])
                self.criterion.append(diag.speed_error_sq + diag.opacity_error_sq_weighted)
                for name, pub in self.diag_pubs.items():
                    pub.publish(Float64(data=float(getattr(diag, name))))
            except ControlError as exc:
                valid = False
                self.get_logger().warning(f"input rejected: {exc}", throttle_duration_sec=2.0)
        if not valid:
            self.rejected += 1  # hold the last command; still answer so lockstep goes on
        self.pub.publish(Float64(data=self.command))

    def _after_gap(self) -> None:
        """Restart the histories when this sample follows a silence of the engine."""
        now = time.monotonic()
        last, self._last_sample_at = self._last_sample_at, now
        if last is None or now - last <= self.max_age:
            return
        self.gaps += 1
        self.controller.reset()
        self.prev_refs = None
        self.get_logger().warning(
            f"engine samples back after {now - last:.1f} s (gap {self.gaps}): held "
            f"T = {self.command:.3f} meanwhile; histories restarted, no update across the gap")

    def check_stale(self) -> None:
        """Wall-clock watchdog: re-send the held command when a begun sample stalls.

        Runs on the steady clock, not sim time, because sim time stops exactly when an
        input is missing; the stalled sample is given up so the next one starts clean.
        """
        if self.gate.samples == 0:
            return  # before the loop has started, a missing topic is only discovery
        stale = self.gate.stale_topics(self.max_age)
        if stale:
            self.stale_events += 1
            self.gate.abandon()
            self.get_logger().warning(f"stale inputs {stale}: holding T = {self.command:.3f}",
                                      throttle_duration_sec=2.0)
            self.pub.publish(Float64(data=self.command))

    def on_set_parameters(self, params: list[Parameter[Any]]) -> SetParametersResult:
        """Apply live changes of ``eta_op`` and ``learning`` (``ros2 param set``).

        A value the controller refuses fails the whole set request with its reason,
        rather than being stored as a parameter the controller does not use.
        """
        for p in params:
            if p.name not in ("eta_op", "learning"):
                return SetParametersResult(
                    successful=False,
                    reason=f"{p.name} is read at start only: restart the node to change it")
            try:
                if p.name == "eta_op":
                    self.controller.eta_op = float(p.value)
                else:
                    self.controller.learning = bool(p.value)
            except (ControlError, TypeError, ValueError) as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def close(self) -> None:
        """Save the learned weights if ``save_weights`` is set (idempotent)."""
        if self.save_to:
            path = save_controller(self.controller, Path(self.save_to))
            self.get_logger().info(f"controller weights saved to {path}")
            self.save_to = ""


def _build(model_dir: str, weights: str, config: ControllerConfig) -> NeuralController:
    """Load the direct model (and optionally saved weights); errors become parameter errors."""
    if not model_dir:
        raise ParameterError("controller needs model:=MODEL_DIR (from `diesel-ros identify`)")
    from diesel_ros.identification import load_model
    from diesel_ros.nnsysid import IdentificationError

    try:
        direct = NeuralDirectModel(load_model(Path(model_dir)))
        if weights:
            loaded = load_controller(Path(weights), direct)
            loaded.eta_op, loaded.learning = config.eta_op, config.learning_enabled
            return loaded
        return NeuralController(direct, config)
    except (IdentificationError, ControlError) as exc:
        raise ParameterError(str(exc)) from exc


def main(args: list[str] | None = None) -> None:
    """``ros2 run diesel_ros controller``: ``save_weights`` is written on every kind of stop."""
    sys.exit(run_node(ControllerNode, args, finalize=lambda n: n.close()))


if __name__ == "__main__":
    main()
