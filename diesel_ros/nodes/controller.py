"""``controller`` node: the neural controller NN_U of eq. (23), learning online by eq. (21).

Per engine sample k it takes R(k), P(k), airflow(k), Op(k) and the reference previews
R_ref(k+1) (/reference/speed) and Op_ref(k+d) (/reference/opacity, published d samples
ahead), learns from the previous command through the Jacobians of the identified model,
and publishes T(k) on /engine/pump_position. ``eta_op`` and ``learning`` can be changed
live (``ros2 param set /controller eta_op 0.5``); every other parameter is read-only.
Diagnostics go to /controller/*. With no ``model`` it learns through the model shipped
in the package (``share/diesel_ros/models/default``), as the launch file does.

The gate, the held command, the watchdog and the gap rule are the driver's
(:mod:`diesel_ros.nodes.driver`): when engine samples stop the controller holds and
learns nothing; when they come back after more than ``stale_periods`` periods, its
histories start over (the weights are kept), so the first update after the gap never
pairs a command with outputs from the other side of it.
"""

from __future__ import annotations

import sys
from collections import deque
from dataclasses import replace
from pathlib import Path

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
from diesel_ros.nodes.driver import DriverNode, DriverStats
from diesel_ros.nodes.options import OpacityPenalty
from diesel_ros.nodes.parameters import (
    LiveParameter,
    ParameterError,
    check_number,
    declare_bool,
    declare_choice,
    declare_dataclass,
    declare_float,
    declare_model,
    declare_str,
    serve_live_parameters,
)
from diesel_ros.nodes.qos import SAMPLE_QOS
from diesel_ros.nodes.runtime import run_node

INPUTS = topics.MODEL_CONTROLLER_INPUTS
DIAGNOSTICS = ("speed_error_sq", "opacity_error_sq_weighted", "update_norm", "trace_p",
               "opacity_predicted", "command_unsaturated")


class ControllerNode(DriverNode):
    """Wires a :class:`NeuralController` to the engine, reference and diagnostic topics."""

    def __init__(self, **kwargs: object) -> None:
        super().__init__("controller", INPUTS, **kwargs)
        model_dir = declare_model(self)
        weights = declare_str(self, "weights", "", "controller directory to start from")
        self.save_to = declare_str(self, "save_weights", "", "save weights here on exit")
        eta_op = declare_float(self, "eta_op", 0.2, 0.0, 1e6, "opacity weighting eta_Op",
                               live=True)
        learning = declare_bool(self, "learning", True, "update the weights online", live=True)
        penalty = declare_choice(self, "opacity_penalty", OpacityPenalty.TWO_SIDED,
                                 "opacity term of (22): the paper's two-sided error or only "
                                 "the excess over Op_ref")
        ts = declare_float(self, "sample_time", 0.1, 1e-4, 10.0, "engine sample period, s")
        net = declare_dataclass(self, NetworkConfig, prefix="network.")
        law = declare_dataclass(self, LearningConfig, prefix="learning.")
        self.controller = _build(model_dir, weights, ControllerConfig(
            network=net, learning=law, eta_op=eta_op, learning_enabled=learning,
            opacity_penalty=penalty.value))
        self.diag_pubs = {n: self.create_publisher(Float64, f"/controller/{n}", SAMPLE_QOS)
                          for n in DIAGNOSTICS}
        self.prev_refs: tuple[float, float] | None = None
        # e_y^2 + eta_Op e_z^2 of each sample (the newest term of criterion (22))
        self.criterion: deque[float] = deque(maxlen=1_000_000)
        serve_live_parameters(self, {
            # checked by the core's own rule (a config with the new value), not applied
            "eta_op": LiveParameter(check_number(
                lambda v: replace(self.controller.config, eta_op=v)), self._set_eta),
            "learning": LiveParameter(_check_bool, self._set_learning)})
        self.start_driving(ts, self.controller.config.network.init_command)
        self.get_logger().info(f"controller started: model {model_dir}, eta_op {eta_op}, "
                               f"d = {self.controller.delay}")

    def compute(self, values: dict[str, float]) -> float:
        """Learn from the previous command, then T(k) for engine sample k.

        The previous sample's previews are kept: they are R_ref(k) and Op_ref(k+d-1), the
        targets this sample's outputs are judged against (:class:`ReferenceWindow`).
        """
        r_next, op_next = values[topics.REFERENCE_SPEED], values[topics.REFERENCE_OPACITY]
        r_now, op_now = self.prev_refs or (r_next, op_next)
        self.prev_refs = (r_next, op_next)
        command, diag = self.controller.step(
            values[topics.SPEED], values[topics.AIRFLOW], values[topics.OPACITY],
            ReferenceWindow(r_now, r_next, op_now, op_next), values[topics.INTAKE_PRESSURE])
        self.criterion.append(diag.speed_error_sq + diag.opacity_error_sq_weighted)
        for name, pub in self.diag_pubs.items():
            pub.publish(Float64(data=float(getattr(diag, name))))
        return command

    def after_gap(self) -> str:
        """Restart the histories (the weights are kept): no update across the gap."""
        self.controller.reset()
        self.prev_refs = None
        return "histories restarted, no update across the gap"

    def stats(self) -> DriverStats:
        """The driver's counters and the per-sample criterion."""
        return replace(super().stats(), criterion=list(self.criterion))

    def _set_eta(self, value: float) -> None:
        self.controller.eta_op = value
        self.get_logger().info(f"eta_op = {value} from now on")

    def _set_learning(self, value: bool) -> None:
        self.controller.learning = value
        self.get_logger().info(f"learning {'on' if value else 'off'} from now on")

    def close(self) -> None:
        """Save the learned weights if ``save_weights`` is set (idempotent)."""
        if self.save_to:
            path = save_controller(self.controller, Path(self.save_to))
            self.get_logger().info(f"controller weights saved to {path}")
            self.save_to = ""


def _check_bool(value: object) -> bool:
    if not isinstance(value, bool):
        raise TypeError(f"must be true or false, got {value!r}")
    return value


def _build(model_dir: Path, weights: str, config: ControllerConfig) -> NeuralController:
    """Load the direct model (and optionally saved weights); errors become parameter errors."""
    from diesel_ros.identification import load_model
    from diesel_ros.nnsysid import IdentificationError

    try:
        direct = NeuralDirectModel(load_model(model_dir))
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
