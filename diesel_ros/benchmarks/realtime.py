"""The engine node's realtime mode: deadline misses and jitter of its 1/Ts timer."""

from __future__ import annotations

import numpy as np

from diesel_ros.nodes.engine import EngineNode
from diesel_ros.nodes.parameters import overrides
from diesel_ros.system.session import LocalSession


def run(rate_hz: float = 100.0, seconds: float = 60.0) -> dict[str, object]:
    """Run the engine alone in realtime mode; lateness of each tick vs its ideal time."""
    with LocalSession() as session:
        engine = session.add(EngineNode, parameter_overrides=overrides(
            mode="realtime", sample_time=1.0 / rate_hz, wait_for_subscribers=0,
            start_delay=0.0))
        n = int(rate_hz * seconds)
        session.spin_until(lambda: len(engine.tick_lateness) >= n, timeout=seconds * 3,
                           what="realtime run")
        late = np.asarray(engine.tick_lateness)[:n]
        return {
            "rate_hz": rate_hz,
            "seconds": seconds,
            "ticks": float(len(late)),
            "deadline_misses": float(engine.overruns),
            "jitter_p50_ms": float(np.percentile(np.abs(late), 50) * 1e3),
            "jitter_p99_ms": float(np.percentile(np.abs(late), 99) * 1e3),
            "jitter_max_ms": float(np.max(np.abs(late)) * 1e3),
            # where the misses fell: at the start (set-up) or anywhere (the machine)
            "miss_ticks": [int(i) for i in np.flatnonzero(late > 1.0 / rate_hz)[:10]],
        }
