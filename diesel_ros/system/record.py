"""Recording an identification run: engine, excitation and recorder in lockstep.

What ``diesel-ros record`` runs, in one process and as fast as the machine allows.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import TYPE_CHECKING

from diesel_ros.nodes.parameters import overrides
from diesel_ros.progress import Progress
from diesel_ros.system.session import LocalSession

if TYPE_CHECKING:
    from diesel_ros.nodes.excitation import ExcitationNode

__all__ = ["REALISTIC_NOISE", "add_recorded_loop", "record"]

#: Measurement noise of the shipped bags (standard deviations): speed 5 rpm, intake
#: pressure 1 kPa, airflow 1 % of reading, opacity 0.5 % absolute.
REALISTIC_NOISE = {"noise_speed": 5.0, "noise_intake_pressure": 1.0,
                   "noise_airflow_relative": 0.01, "noise_opacity": 0.5}


def record(out: Path, n_samples: int, *, seed: int = 0, signal: str = "aprbs",
           noise: bool = False, sample_time: float = 0.1, executor: str = "single",
           excitation: dict[str, float] | None = None, tap: bool = True) -> None:
    """Record ``n_samples`` engine samples (k = 0 .. n-1) driven by an excitation.

    ``tap``: the recorder takes the engine's and the excitation's messages from their
    ``publish`` calls (:mod:`diesel_ros.nodes.recorder_tap`, lossless without an
    acknowledgment); False reads them through DDS with the per-sample acknowledgment, the
    way a recorder in another process does (docs/BENCHMARKS.md compares the two).
    """
    from diesel_ros.nodes.recorder import Recorder

    started = time.monotonic()
    with LocalSession(executor) as session:
        recorder = session.add(Recorder, parameter_overrides=overrides(
            output=str(out), sample_time=sample_time, discovery_period=0.0,
            acknowledge=not tap,  # lossless, on either executor
            stamp="publication"))
        exc = add_recorded_loop(session, n_samples, tap=tap, seed=seed, signal=signal,
                                noise=noise, sample_time=sample_time, executor=executor,
                                excitation=excitation)
        if tap:
            session.tap(recorder)
        report = Progress("record", n_samples)
        session.spin_until(lambda: report(exc.k) >= n_samples,
                           timeout=60.0 + n_samples * 0.05, what="recording")
        session.drain()
        recorder.close()
    print(f"recorded {n_samples} samples ({(n_samples - 1) * sample_time:.1f} s of engine "
          f"time) in {time.monotonic() - started:.1f} s", flush=True)


def add_recorded_loop(session: LocalSession, n_samples: int, *, tap: bool, seed: int = 0,
                      signal: str = "aprbs", noise: bool = False, sample_time: float = 0.1,
                      executor: str = "single",
                      excitation: dict[str, float] | None = None) -> ExcitationNode:
    """Add the excitation and the lockstep engine of a recording (the recorder is added first).

    With ``tap`` the engine waits for the excitation alone and for no acknowledgment (the
    recorder reads no output through DDS); without, for the recorder's reader and ack too.
    The benchmark of the recording figure builds its loop here, so it measures this one.
    """
    from diesel_ros.nodes.engine import EngineNode
    from diesel_ros.nodes.excitation import ExcitationNode

    engine_params: dict[str, object] = {"mode": "lockstep", "max_samples": n_samples,
                                        "sample_time": sample_time,
                                        # the excitation, and the recorder's DDS reader
                                        "wait_for_subscribers": 1 if tap else 2,
                                        "start_delay": 0.05,
                                        "wait_for_recorder": not tap,
                                        # its command callback: with or without message info
                                        "executor": executor}
    if noise:
        engine_params.update(REALISTIC_NOISE, noise_seed=seed + 1000)
    exc = session.add(ExcitationNode, parameter_overrides=overrides(
        signal=signal, seed=seed, sample_time=sample_time, **(excitation or {})))
    session.add(EngineNode, parameter_overrides=overrides(**engine_params))
    return exc
