"""The same PI governor as my_controller.py, on diesel_ros's driver node.

``DriverNode`` (diesel_ros/nodes/driver.py) holds what every node that drives the pump
must get right, so a controller only computes T(k) from a complete sample:

- it answers each engine sample exactly once, whatever order the topics arrive in;
- a sample with a NaN or inf value (or one ``compute`` refuses with a ``ControlError``)
  is answered with the held command, so a lockstep engine never waits forever;
- a sample begun but left incomplete for ``stale_periods`` periods is given up and
  answered with the held command; after a silence, ``after_gap`` is called;
- ``rejected``, ``stale_events`` and ``gaps`` count what happened.

Run it as my_controller.py (``python docs/examples/my_driver.py --ros-args -p kp:=0.0015``),
or test it with the ``diesel_loop`` fixture: ``diesel_loop(MyDriver, 200)``.
"""

from __future__ import annotations

import sys
from typing import Any

from diesel_ros import topics
from diesel_ros.nodes.driver import DriverNode
from diesel_ros.nodes.parameters import declare_float
from diesel_ros.nodes.runtime import run_node


class MyDriver(DriverNode):
    """PI speed governor: T(k) = clamp(kp·e + I, 0, 1), e = R_ref(k+1) − R(k), anti-windup."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("my_driver", (topics.SPEED, topics.REFERENCE_SPEED), **kwargs)
        self.kp = declare_float(self, "kp", 0.0015, 1e-9, 1.0, "pump position per rpm")
        self.ti = declare_float(self, "ti", 0.4, 1e-3, 100.0, "integral time, s")
        self.ts = declare_float(self, "sample_time", 0.1, 1e-4, 10.0, "Ts, s")
        self.integral = declare_float(self, "initial_command", 0.3, 0.0, 1.0,
                                      "where the integrator starts")
        self.start_driving(self.ts, self.integral)

    def compute(self, values: dict[str, float]) -> float:
        """One PI step on a complete, finite sample."""
        error = values[topics.REFERENCE_SPEED] - values[topics.SPEED]
        unclamped = self.kp * error + self.integral
        winding_up = (unclamped > 1.0 and error > 0) or (unclamped < 0.0 and error < 0)
        if not winding_up:
            self.integral = min(max(self.integral + self.kp * self.ts / self.ti * error,
                                    0.0), 1.0)
        return min(max(unclamped, 0.0), 1.0)


if __name__ == "__main__":
    sys.exit(run_node(MyDriver))
