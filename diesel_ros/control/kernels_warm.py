"""Compile the controller's kernels into numba's on-disk cache: ``make install`` runs this.

It also compiles the NNOE fit's two loops (:func:`diesel_ros.nnsysid.problems.compile_kernels`).

The kernels of :mod:`.kernels` and :mod:`.kernels_model` are compiled on their first call
and kept on disk (``cache=True``), keyed by the source file; a reinstall writes new source
files, so the first controller to run after it would compile: some 20 s of CPU, on a
2-core machine under load over a minute of wall time, inside a node's first sample. Run
once after installing (``python -m diesel_ros.control.kernels_warm``, from a directory
where ``diesel_ros`` resolves to the installed copy), every later start loads the cache.

It runs one short closed loop of each route the controller has: the fused sample kernel
(a packed direct model) and the kernel-per-step route (a direct model in Python), both
input sets, so every signature a node calls is compiled.
"""

from __future__ import annotations

import sys
import time

from ..nnsysid.problems import compile_kernels
from .controller import ControllerConfig, NeuralController, ReferenceWindow
from .direct_model import NeuralDirectModel
from .history import SignalHistory
from .kernels import COMPILED, eq21_along, frobenius2
from .learning import LearningConfig
from .network import NetworkConfig
from .surrogate import paper_structure_model


class _PythonModel:
    """A direct model the kernels cannot pack (the controller then asks it in Python)."""

    delay = 2
    history_depth = 4

    def speed_sensitivity(self, history: SignalHistory) -> float:
        """A constant dR/dT(k-1)."""
        return 400.0

    def predict_opacity(self, history: SignalHistory) -> tuple[float, float]:
        """The last opacity, with a constant sensitivity."""
        return history.value("opacity", history.latest("opacity")), 5.0


def warm() -> float:
    """Compile (or load) every kernel signature the controller uses; seconds it took."""
    t0 = time.perf_counter()
    refs = ReferenceWindow(1500.0, 1510.0, 1.0, 1.0)
    for inputs in ("paper", "extended"):
        cfg = ControllerConfig(network=NetworkConfig(inputs=inputs), eta_op=0.5)
        for model in (NeuralDirectModel(paper_structure_model()), _PythonModel()):
            ctrl = NeuralController(model, cfg)
            for k in range(4):
                ctrl.step(1500.0 + k, 0.2, 2.0, refs, 180.0)
    w = ctrl.weights
    eq21_along(w, ctrl.factor, w, 0.1, -0.1, 0.1, -0.1, 1.0, 0.5, LearningConfig())
    frobenius2(ctrl.factor)
    return time.perf_counter() - t0


def main() -> None:
    """Warm the cache and say how long it took (nothing to do without numba)."""
    if not COMPILED:
        print("diesel_ros.control.kernels_warm: kernels not compiled (DIESEL_ROS_JIT=0 or "
              "no numba): nothing to warm")
        return
    print(f"diesel_ros.control kernels compiled or loaded in {warm():.1f} s", file=sys.stderr)
    t0 = time.perf_counter()
    if compile_kernels():  # the NNOE fit's loops (diesel_ros.nnsysid._kernels)
        print(f"diesel_ros.nnsysid kernels compiled or loaded in {time.perf_counter() - t0:.1f} s",
              file=sys.stderr)


if __name__ == "__main__":
    main()
