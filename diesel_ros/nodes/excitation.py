"""``excitation`` node: the identification input signal on /engine/pump_position.

Paced by the engine: each complete engine sample k is answered with the excitation's
value for sample k (APRBS, PRBS, multi-level steps or chirp; seeded), so a lockstep run
is reproducible sample for sample.
"""

from __future__ import annotations

import sys
from typing import Any

from rclpy.node import Node
from std_msgs.msg import Float64

from diesel_ros import topics
from diesel_ros.nodes.gate import SampleGate
from diesel_ros.nodes.options import ExcitationSignal
from diesel_ros.nodes.parameters import (
    ParameterError,
    declare_choice,
    declare_float,
    declare_float_list,
    declare_int,
    node_kwargs,
)
from diesel_ros.nodes.qos import SAMPLE_QOS
from diesel_ros.nodes.runtime import run_node
from diesel_ros.signals.excitation import ExcitationError, ExcitationGenerator


class ExcitationNode(Node):
    """Publishes one pump position per engine sample."""

    def __init__(self, **kwargs: object) -> None:
        super().__init__("excitation", **node_kwargs(kwargs))
        kind = declare_choice(self, "signal", ExcitationSignal.APRBS, "excitation signal")
        seed = declare_int(self, "seed", 0, 0, 2**31 - 1, "random seed of the signal")
        ts = declare_float(self, "sample_time", 0.1, 1e-4, 10.0, "engine sample period, s")
        params: dict[str, Any] = {
            "low": declare_float(self, "low", 0.1, 0.0, 1.0, "lowest pump position"),
            "high": declare_float(self, "high", 0.8, 0.0, 1.0, "highest pump position"),
        }
        if kind in (ExcitationSignal.APRBS, ExcitationSignal.PRBS):
            params["min_hold"] = declare_float(self, "min_hold", 0.5, 0.0, 3600.0,
                                                 "shortest hold, s")
            params["max_hold"] = declare_float(self, "max_hold", 5.0, 0.0, 3600.0,
                                                 "longest hold, s")
        elif kind is ExcitationSignal.STEPS:
            params = {"levels": declare_float_list(self, "levels", [0.2, 0.5, 0.3, 0.7],
                                                     "pump positions, held in turn"),
                      "hold": declare_float(self, "hold", 5.0, 0.0, 3600.0, "hold, s")}
        else:
            params.update(
                f0=declare_float(self, "f0", 0.01, 0.0, 100.0, "start frequency, Hz"),
                f1=declare_float(self, "f1", 1.0, 0.0, 100.0, "end frequency, Hz"),
                duration=declare_float(self, "duration", 600.0, 0.0, 1e6, "sweep length, s"),
            )
        try:
            self.signal = ExcitationGenerator(kind.value, ts, seed, **params)
        except ExcitationError as exc:
            raise ParameterError(str(exc)) from exc
        self.pub = self.create_publisher(Float64, topics.PUMP_POSITION, SAMPLE_QOS)
        self.gate = SampleGate(self, (topics.SPEED,), self.on_sample)
        self.k = 0
        self.get_logger().info(f"excitation started: {kind}, seed {seed}")

    def on_sample(self, _values: dict[str, float], _valid: bool) -> None:
        """Answer each complete engine sample with the excitation's next value.

        The engine outputs themselves are not used, only their arrival: counting samples
        rather than reading /clock keeps the sequence the same whatever the timing.
        """
        self.pub.publish(Float64(data=self.signal.value(self.k)))
        self.k += 1


def main(args: list[str] | None = None) -> None:
    """``ros2 run diesel_ros excitation``: the identification input, one value per sample."""
    sys.exit(run_node(ExcitationNode, args))


if __name__ == "__main__":
    main()
