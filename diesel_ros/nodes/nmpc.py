"""``nmpc`` node: nonlinear model predictive control on the identified model (CasADi).

The same inputs and output as the ``controller`` node, so either drives the engine: per
engine sample k it takes R(k), P(k), airflow(k), Op(k) and the reference previews
R_ref(k+1) (/reference/speed) and Op_ref(k+d) (/reference/opacity), plans T(k..k+H-1)
through the identified model (:mod:`diesel_ros.control.nmpc`) and publishes T(k) on
/engine/pump_position. ``opacity_weight`` can be changed live
(``ros2 param set /nmpc opacity_weight 10``); every other parameter is read-only. Per
sample, /nmpc/solve_ms, /nmpc/fallback (1 when the shifted previous plan was applied),
/nmpc/cost and /nmpc/opacity_predicted (Op_hat(k+d)) are published for diagnosis. With no
``model`` it plans on the model shipped in the package, as the launch file does.

The gate, the held command, the watchdog and the gap rule are the driver's
(:mod:`diesel_ros.nodes.driver`); after a gap the plan and the histories start over from
the held command.
"""

from __future__ import annotations

import math
import sys
from dataclasses import replace
from pathlib import Path

from rclpy.node import Node
from std_msgs.msg import Float64

from diesel_ros import topics
from diesel_ros.control import ControlError
from diesel_ros.control.nmpc import QP_SOLVERS, SOLVERS, NmpcConfig, NmpcController, NmpcStep
from diesel_ros.nodes.driver import DriverNode, DriverStats
from diesel_ros.nodes.options import EngineMode
from diesel_ros.nodes.parameters import (
    LiveParameter,
    ParameterError,
    check_number,
    declare_bool,
    declare_choice,
    declare_float,
    declare_int,
    declare_model,
    declare_str,
    serve_live_parameters,
)
from diesel_ros.nodes.qos import SAMPLE_QOS
from diesel_ros.nodes.runtime import run_node

INPUTS = topics.MODEL_CONTROLLER_INPUTS
DIAGNOSTICS = ("solve_ms", "fallback", "cost", "opacity_predicted")
_MEASURED = {"speed": topics.SPEED, "intake_pressure": topics.INTAKE_PRESSURE,
             "airflow": topics.AIRFLOW, "opacity": topics.OPACITY}


def _declare_config(node: Node) -> NmpcConfig:
    """The NMPC's ROS parameters, each with its range; the config validates the rest."""
    d = NmpcConfig()
    # lockstep: nothing waits in real time, so no wall-clock budget may change a result
    mode = declare_choice(node, "mode", EngineMode.LOCKSTEP, "the engine's pacing: the solve "
                          "budget is max_iter in lockstep, max_iter and max_solve_time in "
                          "realtime")
    budget = declare_float(node, "max_solve_time", 0.1, 1e-3, 60.0,
                           "realtime only: s per sample; slower: the shifted plan is applied")
    try:
        return NmpcConfig(
            horizon=declare_int(node, "horizon", d.horizon, 2, 200,
                                "prediction horizon H, samples (must exceed the model's d)"),
            opacity_weight=declare_float(node, "opacity_weight", d.opacity_weight, 0.0, 1e6,
                                         "weight of the opacity excess over Op_ref; live",
                                         live=True),
            rate_weight=declare_float(node, "rate_weight", d.rate_weight, 0.0, 1e3,
                                      "weight of (T(k+j) - T(k+j-1))^2"),
            max_iter=declare_int(node, "max_iter", d.max_iter, 1, 10000,
                                 "solver iterations per start"),
            max_solve_time=budget if mode is EngineMode.REALTIME else None,
            solver=declare_str(node, "solver", d.solver, "sqp or ipopt", SOLVERS),
            qp_solver=declare_str(node, "qp_solver", d.qp_solver, "the SQP's QP solver",
                                  QP_SOLVERS),
            codegen=declare_bool(node, "codegen", d.codegen,
                                 "compile the problem's functions with gcc (cached)"),
            second_start=declare_bool(node, "second_start", d.second_start,
                                      "also start from the steady-state feedforward"),
            init_command=declare_float(node, "init_command", d.init_command, 0.0, 1.0,
                                       "T before the first plan"))
    except ControlError as exc:
        raise ParameterError(str(exc)) from exc


class NmpcNode(DriverNode):
    """Wires an :class:`NmpcController` to the engine, reference and diagnostic topics."""

    def __init__(self, **kwargs: object) -> None:
        super().__init__("nmpc", INPUTS, **kwargs)
        model_dir = declare_model(self)
        ts = declare_float(self, "sample_time", 0.1, 1e-4, 10.0, "engine sample period, s")
        self.controller = _build(model_dir, ts, _declare_config(self))
        self.diag_pubs = {n: self.create_publisher(Float64, f"/nmpc/{n}", SAMPLE_QOS)
                          for n in DIAGNOSTICS}
        # checked by the core's own rule (a config with the new value), not applied
        serve_live_parameters(self, {"opacity_weight": LiveParameter(check_number(
            lambda v: replace(self.controller.config, opacity_weight=v)), self._set_weight)})
        self.start_driving(ts, self.controller.command)
        c = self.controller
        self.get_logger().info(f"nmpc started: model {model_dir}, H = {c.horizon}, "
                               f"d = {c.delay}, opacity_weight {c.opacity_weight}")

    def compute(self, values: dict[str, float]) -> float:
        """Plan T(k..k+H-1) from sample k; T(k) answers it."""
        outputs = {name: values[topic] for name, topic in _MEASURED.items()}
        step = self.controller.step(outputs, values[topics.REFERENCE_SPEED],
                                    values[topics.REFERENCE_OPACITY])
        self._publish_diagnostics(step)
        return step.command

    def after_gap(self) -> str:
        """Forget the plan and the histories; the held command is T(k-1) of the next plan."""
        held = self.command
        self.controller.reset()
        self.controller.command = held
        return "plan and histories restarted from the held command"

    def _publish_diagnostics(self, step: NmpcStep) -> None:
        if step.fallback:
            self.get_logger().warning(f"solve failed ({step.status}): shifted plan applied",
                                      throttle_duration_sec=2.0)
        values = {"solve_ms": step.solve_ms, "fallback": float(step.fallback),
                  "cost": step.cost, "opacity_predicted": step.opacity_predicted}
        for name, pub in self.diag_pubs.items():
            pub.publish(Float64(data=float(values[name])))

    def _set_weight(self, value: float) -> None:
        self.controller.opacity_weight = value
        self.get_logger().info(f"opacity_weight = {value} from now on")

    def stats(self) -> DriverStats:
        """The driver's counters and the solve times of every sample."""
        return replace(super().stats(), solve_ms=list(self.controller.solve_ms),
                       solve_cpu_ms=list(self.controller.solve_cpu_ms))

    def solve_stats(self) -> dict[str, float]:
        """Median and p99 solve time (ms), failures and slow solves so far."""
        return self.controller.solve_stats()


def _build(model_dir: Path, sample_time: float, config: NmpcConfig) -> NmpcController:
    """Load the model and build the solver; errors become parameter errors."""
    from diesel_ros.identification import load_model
    from diesel_ros.nnsysid import IdentificationError

    try:
        model = load_model(model_dir)
        if not math.isclose(model.sample_time, sample_time, rel_tol=1e-6):
            raise ParameterError(f"sample_time {sample_time} s differs from the model's "
                                 f"{model.sample_time} s")
        return NmpcController(model, config)
    except (IdentificationError, ControlError) as exc:
        raise ParameterError(str(exc)) from exc


def main(args: list[str] | None = None) -> None:
    """``ros2 run diesel_ros nmpc``: exit code 2 for a bad parameter, else 0."""
    sys.exit(run_node(NmpcNode, args))


if __name__ == "__main__":
    main()
