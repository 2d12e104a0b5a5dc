"""``VirtualEngine(compiled=False)``: the realtime engine's integrator, without numba.

A realtime engine has a whole period per sample and integrates interpreted, so it starts
without importing numba and loading the cached machine code (over a second); it must
give the very samples of the compiled engine, and really leave numba out.
"""

from __future__ import annotations

import json
import subprocess
import sys

from diesel_ros.engine import EngineConfig, VirtualEngine

PUMPS = [0.3, 0.3, 0.8, 0.8, 0.8, 0.05, 1.2, -0.1, 0.5, 0.5] * 3


def _samples(compiled: bool) -> list[list[float]]:
    engine = VirtualEngine(EngineConfig(noise_speed=3.0, noise_opacity=0.5, noise_seed=7),
                           compiled=compiled)
    out = [engine.reset()] + [engine.step(t) for t in PUMPS]
    return [list(o.as_dict().values()) for o in out]


def test_interpreted_and_compiled_give_the_same_bits() -> None:
    assert _samples(compiled=False) == _samples(compiled=True)


def test_the_interpreted_engine_does_not_import_numba() -> None:
    code = ("import json, sys; from diesel_ros.engine import EngineConfig, VirtualEngine; "
            "e = VirtualEngine(EngineConfig(), compiled=False); e.step(0.5); "
            "print(json.dumps(sorted(m for m in sys.modules if m.split('.')[0] in "
            "('numba', 'llvmlite'))))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120, check=True)
    assert json.loads(done.stdout.strip().splitlines()[-1]) == []
