"""Paper section 2: neural output-error identification of the Diesel engine (ROS-free).

:class:`NNOE` is a MISO neural output-error model trained with Levenberg-Marquardt on the
true simulation gradient (the method of Nørgaard's NNSYSID: nnoe, marq, nnfpe);
:func:`select_structure` chooses its regressors and hidden units by FPE (Figure 2);
:class:`DieselEngineModel` connects four of them into the engine model of eq. (6), which
:func:`identify_engine` identifies from two records and :func:`save_model` /
:func:`load_model` keep on disk; :class:`NeuralEnginePlant` runs it behind the engine
node's Plant protocol. For any other system, :func:`fit_model` fits one MISO model
(an NNOE chosen by held-out free-run error, or a torch deep model) to experiments read
by :func:`load_experiments` from CSV files or bags. Errors derive from
:class:`IdentificationError`.
"""

from .dataset import Experiment, load_experiments
from .engine_model import SIGNALS, DieselEngineModel, SubModel
from .errors import IdentificationError, ModelFileError, NotFittedError
from .fpe import fpe
from .generic import FittedModel, fit_model, load_model_dir, save_model_dir
from .heldout import SearchSpace, select_nnoe
from .identify import IdentificationOptions, fit_percent, identify_engine
from .marquardt import marquardt
from .nnoe import NNOE
from .plant import NeuralEnginePlant
from .problems import nnoe_sensitivities
from .selection import StructureSelection, select_structure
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
