"""Recording an identification run: engine, excitation and recorder in lockstep.

What ``diesel-ros record`` runs, in one process and as fast as the machine allows.
"""

from __future__ import annotations

import time
from pathlib import Path

from diesel_ros.nodes.parameters import overrides
from diesel_ros.progress import Progress
from diesel_ros.system.session import LocalSession

__all__ = ["REALISTIC_NOISE", "record"]

#: Measurement noise of the shipped bags (standard deviations): speed 5 rpm, intake
#: pressure 1 kPa, airflow 1 % of reading, opacity 0.5 % absolute.
REALISTIC_NOISE = {"noise_speed": 5.0, "noise_intake_pressure": 1.0,
                   "noise_airflow_relative": 0.01, "noise_opacity": 0.5}


def record(out: Path, n_samples: int, *, seed: int = 0, signal: str = "aprbs",
           noise: bool = False, sample_time: float = 0.1, executor: str = "single",
           excitation: dict[str, float] | None = None) -> None:
    """Record ``n_samples`` engine samples (k = 0 .. n-1) driven by an excitation."""
    from diesel_ros.nodes.engine import EngineNode
    from diesel_ros.nodes.excitation import ExcitationNode
    from diesel_ros.nodes.recorder import Recorder

    engine_params: dict[str, object] = {"mode": "lockstep", "max_samples": n_samples,
                                        "sample_time": sample_time,
                                        "wait_for_subscribers": 2,  # recorder, excitation
                                        "start_delay": 0.05,
                                        "wait_for_recorder": True,
                                        # its command callback: with or without message info
                                        "executor": executor}
    if noise:
        engine_params.update(REALISTIC_NOISE, noise_seed=seed + 1000)
    started = time.monotonic()
    with LocalSession(executor) as session:
        recorder = session.add(Recorder, parameter_overrides=overrides(
            output=str(out), sample_time=sample_time, discovery_period=0.0,
            acknowledge=True,  # lossless, on either executor
            stamp="publication"))
        exc = session.add(ExcitationNode, parameter_overrides=overrides(
            signal=signal, seed=seed, sample_time=sample_time, **(excitation or {})))
        session.add(EngineNode, parameter_overrides=overrides(**engine_params))
        report = Progress("record", n_samples)
        session.spin_until(lambda: report(exc.k) >= n_samples,
                           timeout=60.0 + n_samples * 0.05, what="recording")
        session.drain()
        recorder.close()
    print(f"recorded {n_samples} samples ({(n_samples - 1) * sample_time:.1f} s of engine "
          f"time) in {time.monotonic() - started:.1f} s", flush=True)
