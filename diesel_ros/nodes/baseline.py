"""``baseline`` node: PI speed governor under a static smoke-limiter map.

What production ECUs do, and what the neural controller must beat during transients:
T = min(PI(R_ref - R), T_max(R, P)), where the map T_max keeps lambda >= lambda_min from
boost pressure and speed. It takes /reference/speed (R_ref(k+1) at sample k, the same
preview the neural controller sees) and answers every engine sample. Every parameter is
read at start only.

The gate, the held command, the watchdog and the gap rule are the driver's
(:mod:`diesel_ros.nodes.driver`): when engine samples stop it holds its last command and
its integrator (nothing is integrated without a sample), and a sample left incomplete for
``stale_periods`` periods is given up and answered with the held command, so a sample
after the silence is never completed with values from before it.
"""

from __future__ import annotations

import sys

from diesel_ros import topics
from diesel_ros.control import BaselineConfig, BaselineController
from diesel_ros.nodes.driver import DriverNode
from diesel_ros.nodes.parameters import declare_dataclass
from diesel_ros.nodes.runtime import run_node

# The opacity reference is not used, but waited for: a sample is then whole (its
# previews published) when the command goes out, in a bag of a replay too.
INPUTS = (topics.SPEED, topics.INTAKE_PRESSURE, topics.REFERENCE_SPEED,
          topics.REFERENCE_OPACITY)


class BaselineNode(DriverNode):
    """Wires a :class:`BaselineController` to the engine and reference topics."""

    def __init__(self, **kwargs: object) -> None:
        super().__init__("baseline", INPUTS, **kwargs)
        self.controller = BaselineController(declare_dataclass(self, BaselineConfig))
        config = self.controller.config
        self.start_driving(config.sample_time, config.initial_integral)
        self.get_logger().info("baseline started")

    def compute(self, values: dict[str, float]) -> float:
        """T(k) = min(PI(R_ref(k+1) - R(k)), T_max(R(k), P(k)))."""
        return self.controller.step(values[topics.SPEED], values[topics.INTAKE_PRESSURE],
                                    values[topics.REFERENCE_SPEED])

    def after_gap(self) -> str:
        """Nothing to restart: the integrator held through the silence."""
        return "integrator held"


def main(args: list[str] | None = None) -> None:
    """``ros2 run diesel_ros baseline``: exit code 2 for a bad parameter, else 0."""
    sys.exit(run_node(BaselineNode, args))


if __name__ == "__main__":
    main()
