"""Paper section 3: the neural controller NN_U trained online by eq. (21), and a baseline.

:class:`NeuralController` computes the pump position with NN_U (eq. (23)) and, at every
sample, updates its weights by the two rank-one Gauss-Newton steps of eq. (21) on the
criterion (22): speed tracking plus eta_Op times the opacity constraint, with the engine
Jacobians taken from a direct model (:class:`DirectModel`; :class:`NeuralDirectModel`
adapts the identified :class:`~diesel_ros.identification.DieselEngineModel`).
:class:`BaselineController` is the production-style PI governor under a smoke-limiter
map. :func:`run_closed_loop` and :func:`closed_loop_metrics` run and score either one
without ROS; :func:`save_controller` and :func:`load_controller` keep a trained controller
on disk. ROS-free: the nodes wrap these objects. Errors derive from :class:`ControlError`.

Each name is imported on first use (diesel_ros.lazy): the engine node needs the
limp-home governor and the baseline node its PI governor, not the neural controller's
compiled kernels (numba and its cache), which would double their start-up.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from diesel_ros.lazy import make_lazy

if TYPE_CHECKING:
    from .baseline import BaselineConfig, BaselineController, SmokeLimiterMap
    from .controller import ControllerConfig, NeuralController, ReferenceWindow, StepDiagnostics
    from .direct_model import DirectModel, NeuralDirectModel
    from .errors import (
        ControlConfigError,
        ControlError,
        ControlInputError,
        ControllerFileError,
        ControllerFileNotFoundError,
        CorruptControllerFileError,
        ModelInterfaceError,
    )
    from .history import SignalHistory
    from .learning import LearningConfig, update_eq16, update_eq21
    from .metrics import (
        closed_loop_metrics,
        opacity_excess,
        opacity_peak,
        speed_rmse,
        speed_rmse_transient,
    )
    from .network import ControllerNetwork, NetworkConfig
    from .persistence import load_controller, save_controller
    from .runner import ClosedLoopController, run_closed_loop, train_online
    from .surrogate import fit_surrogate, paper_structure_model

__all__ = [
    "BaselineConfig",
    "BaselineController",
    "ClosedLoopController",
    "ControlConfigError",
    "ControlError",
    "ControlInputError",
    "ControllerConfig",
    "ControllerFileError",
    "ControllerFileNotFoundError",
    "ControllerNetwork",
    "CorruptControllerFileError",
    "DirectModel",
    "LearningConfig",
    "ModelInterfaceError",
    "NetworkConfig",
    "NeuralController",
    "NeuralDirectModel",
    "ReferenceWindow",
    "SignalHistory",
    "SmokeLimiterMap",
    "StepDiagnostics",
    "closed_loop_metrics",
    "fit_surrogate",
    "load_controller",
    "opacity_excess",
    "opacity_peak",
    "paper_structure_model",
    "run_closed_loop",
    "save_controller",
    "speed_rmse",
    "speed_rmse_transient",
    "train_online",
    "update_eq16",
    "update_eq21",
]

#: public name -> the submodule that defines it.
_SOURCES: dict[str, str] = {
    "BaselineConfig": "baseline",
    "BaselineController": "baseline",
    "ClosedLoopController": "runner",
    "ControlConfigError": "errors",
    "ControlError": "errors",
    "ControlInputError": "errors",
    "ControllerConfig": "controller",
    "ControllerFileError": "errors",
    "ControllerFileNotFoundError": "errors",
    "ControllerNetwork": "network",
    "CorruptControllerFileError": "errors",
    "DirectModel": "direct_model",
    "LearningConfig": "learning",
    "ModelInterfaceError": "errors",
    "NetworkConfig": "network",
    "NeuralController": "controller",
    "NeuralDirectModel": "direct_model",
    "ReferenceWindow": "controller",
    "SignalHistory": "history",
    "SmokeLimiterMap": "baseline",
    "StepDiagnostics": "controller",
    "closed_loop_metrics": "metrics",
    "fit_surrogate": "surrogate",
    "load_controller": "persistence",
    "opacity_excess": "metrics",
    "opacity_peak": "metrics",
    "paper_structure_model": "surrogate",
    "run_closed_loop": "runner",
    "save_controller": "persistence",
    "speed_rmse": "metrics",
    "speed_rmse_transient": "metrics",
    "train_online": "runner",
    "update_eq16": "learning",
    "update_eq21": "learning",
}

make_lazy(__name__, _SOURCES)
