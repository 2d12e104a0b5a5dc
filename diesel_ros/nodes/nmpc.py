"""``nmpc`` node: nonlinear model predictive control on the identified model (CasADi).

The same inputs and output as the ``controller`` node, so either drives the engine: per
engine sample k it takes R(k), P(k), airflow(k), Op(k) and the reference previews
R_ref(k+1) (/reference/speed) and Op_ref(k+d) (/reference/opacity), plans T(k..k+H-1)
through the identified model (:mod:`diesel_ros.control.nmpc`) and publishes T(k) on
/engine/pump_position. ``opacity_weight`` can be changed live
(``ros2 param set /nmpc opacity_weight 10``). Per sample, /nmpc/solve_ms,
/nmpc/fallback (1 when the shifted previous plan was applied), /nmpc/cost and
/nmpc/opacity_predicted (Op_hat(k+d)) are published for diagnosis.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Any

from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import Float64

from diesel_ros import topics
from diesel_ros.control import ControlError
from diesel_ros.control.nmpc import QP_SOLVERS, SOLVERS, NmpcConfig, NmpcController, NmpcStep
from diesel_ros.nodes.gate import SampleGate
from diesel_ros.nodes.parameters import (
    ParameterError,
    declare_bool,
    declare_float,
    declare_int,
    declare_str,
    node_kwargs,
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
    mode = declare_str(node, "mode", "lockstep", "the engine's pacing: the solve budget is "
                       "max_iter in lockstep, max_iter and max_solve_time in realtime",
                       ("lockstep", "realtime"))
    budget = declare_float(node, "max_solve_time", 0.1, 1e-3, 60.0,
                           "realtime only: s per sample; slower: the shifted plan is applied")
    try:
        return NmpcConfig(
            horizon=declare_int(node, "horizon", d.horizon, 2, 200,
                                "prediction horizon H, samples (must exceed the model's d)"),
            opacity_weight=declare_float(node, "opacity_weight", d.opacity_weight, 0.0, 1e6,
                                         "weight of the opacity excess over Op_ref; live"),
            rate_weight=declare_float(node, "rate_weight", d.rate_weight, 0.0, 1e3,
                                      "weight of (T(k+j) - T(k+j-1))^2"),
            max_iter=declare_int(node, "max_iter", d.max_iter, 1, 10000,
                                 "solver iterations per start"),
            max_solve_time=budget if mode == "realtime" else None,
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


class NmpcNode(Node):
    """Wires an :class:`NmpcController` to the engine, reference and diagnostic topics."""

    def __init__(self, **kwargs: object) -> None:
        super().__init__("nmpc", **node_kwargs(kwargs))
        model_dir = declare_str(self, "model", "", "identified model directory (required)")
        ts = declare_float(self, "sample_time", 0.1, 1e-4, 10.0, "engine sample period, s")
        stale = declare_int(self, "stale_periods", 10, 1, 10**6,
                            "inputs older than this many periods are stale")
        self.controller = _build(model_dir, ts, _declare_config(self))
        self.pub = self.create_publisher(Float64, topics.PUMP_POSITION, SAMPLE_QOS)
        self.diag_pubs = {n: self.create_publisher(Float64, f"/nmpc/{n}", SAMPLE_QOS)
                          for n in DIAGNOSTICS}
        self.gate = SampleGate(self, INPUTS, self.on_sample)
        self.command = self.controller.command
        self.rejected = 0
        self.stale_events = 0
        self.max_age = stale * ts
        self.add_on_set_parameters_callback(self.on_set_parameters)
        self.create_timer(ts, self.check_stale, clock=Clock(clock_type=ClockType.STEADY_TIME))
        c = self.controller
        self.get_logger().info(f"nmpc started: model {model_dir}, H = {c.horizon}, "
                               f"d = {c.delay}, opacity_weight {c.opacity_weight}")

    def on_sample(self, v: dict[str, float], valid: bool) -> None:
        """Plan and answer engine sample k with T(k); a rejected input holds the command.

        The sample is answered in every case, so a lockstep engine never waits forever.
        """
        if valid:
            try:
                outputs = {name: v[topic] for name, topic in _MEASURED.items()}
                step = self.controller.step(outputs, v[topics.REFERENCE_SPEED],
                                            v[topics.REFERENCE_OPACITY])
                self.command = step.command
                self._publish_diagnostics(step)
            except ControlError as exc:
                valid = False
                self.get_logger().warning(f"input rejected: {exc}", throttle_duration_sec=2.0)
        if not valid:
            self.rejected += 1
        self.pub.publish(Float64(data=self.command))

    def _publish_diagnostics(self, step: NmpcStep) -> None:
        if step.fallback:
            self.get_logger().warning(f"solve failed ({step.status}): shifted plan applied",
                                      throttle_duration_sec=2.0)
        values = {"solve_ms": step.solve_ms, "fallback": float(step.fallback),
                  "cost": step.cost, "opacity_predicted": step.opacity_predicted}
        for name, pub in self.diag_pubs.items():
            pub.publish(Float64(data=float(values[name])))

    def check_stale(self) -> None:
        """Wall-clock watchdog: re-send the held command when a begun sample stalls."""
        if self.gate.samples == 0:
            return
        stale = self.gate.stale_topics(self.max_age)
        if stale:
            self.stale_events += 1
            self.gate.abandon()
            self.get_logger().warning(f"stale inputs {stale}: holding T = {self.command:.3f}",
                                      throttle_duration_sec=2.0)
            self.pub.publish(Float64(data=self.command))

    def on_set_parameters(self, params: list[Parameter[Any]]) -> SetParametersResult:
        """Apply a live ``opacity_weight``; the others need a restart (refused live)."""
        for p in params:
            if p.name == "opacity_weight":
                try:
                    self.controller.opacity_weight = float(p.value)
                except (ControlError, TypeError, ValueError) as exc:
                    return SetParametersResult(successful=False, reason=str(exc))
            elif p.name in ("horizon", "rate_weight", "max_iter", "max_solve_time",
                            "second_start", "model", "sample_time", "mode", "solver",
                            "qp_solver", "codegen"):
                return SetParametersResult(
                    successful=False, reason=f"{p.name} is fixed at start: restart the node")
        return SetParametersResult(successful=True)

    def solve_stats(self) -> dict[str, float]:
        """Median and p99 solve time (ms), failures and slow solves so far."""
        return self.controller.solve_stats()


def _build(model_dir: str, sample_time: float, config: NmpcConfig) -> NmpcController:
    """Load the model and build the solver; errors become parameter errors."""
    if not model_dir:
        raise ParameterError("nmpc needs model:=MODEL_DIR (from `diesel-ros identify`)")
    from diesel_ros.identification import IdentificationError, load_model

    try:
        model = load_model(Path(model_dir))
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
