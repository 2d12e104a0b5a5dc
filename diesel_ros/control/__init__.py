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
"""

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
