"""Paper section 2: the identification of the Diesel engine (ROS-free).

:class:`DieselEngineModel` connects four NNOE sub-models into the engine model of
eq. (6), which :func:`identify_engine` identifies from two records (structure selection by
FPE, Levenberg-Marquardt training, free-run validation) and :func:`save_model` /
:func:`load_model` keep on disk; :class:`NeuralEnginePlant` runs it behind the engine
node's Plant protocol.

The generic engine underneath (:class:`NNOE`, :func:`marquardt`, :func:`fpe`, structure
selection) lives in :mod:`diesel_ros.nnsysid`, the generic ``fit`` in
:mod:`diesel_ros.fitting`. Their names are re-exported below so code written against
the single package of earlier versions keeps working; modules of diesel_ros import them
from where they are defined (test/test_layers.py checks it).
"""

from ..fitting import (
    Experiment,
    FittedModel,
    fit_model,
    load_experiments,
    load_model_dir,
    save_model_dir,
)
from ..nnsysid import (
    NNOE,
    IdentificationError,
    ModelFileError,
    NotFittedError,
    SearchSpace,
    StructureSelection,
    fit_percent,
    fpe,
    marquardt,
    nnoe_sensitivities,
    select_nnoe,
    select_structure,
)
from .engine_model import SIGNALS, DieselEngineModel, SubModel
from .identify import IdentificationOptions, identify_engine
from .plant import NeuralEnginePlant
from .storage import load_model, save_model

__all__ = [
    "NNOE",
    "SIGNALS",
    "DieselEngineModel",
    "Experiment",
    "FittedModel",
    "IdentificationError",
    "IdentificationOptions",
    "ModelFileError",
    "NeuralEnginePlant",
    "NotFittedError",
    "SearchSpace",
    "StructureSelection",
    "SubModel",
    "fit_model",
    "fit_percent",
    "fpe",
    "identify_engine",
    "load_experiments",
    "load_model",
    "load_model_dir",
    "marquardt",
    "nnoe_sensitivities",
    "save_model",
    "save_model_dir",
    "select_nnoe",
    "select_structure",
]
