"""A generic NNSYSID-style engine: neural output-error models of any MISO system (ROS-free).

:class:`NNOE` is a MISO neural output-error model trained with Levenberg-Marquardt
(:func:`marquardt`) on the true simulation gradient, the method of Nørgaard's NNSYSID
(nnoe, marq, nnfpe), and follows the scikit-learn estimator conventions (``get_params``,
``set_params``, :func:`clone`). It fits one record or several separate ones
(``NNOE.fit_segments``). Structures are chosen by FPE (:func:`fpe`,
:func:`select_structure`, the paper's Figure 2) or by free-run error on held-out data
(:func:`select_nnoe`). The small dense solves run on one BLAS thread inside the library
(:func:`one_blas_thread`), whoever calls it. Nothing here knows about engines: the Diesel
pipeline (:mod:`diesel_ros.identification`) and the generic fit (:mod:`diesel_ros.fitting`)
sit on top. Errors derive from :class:`IdentificationError`.
"""

from .blas import one_blas_thread
from .errors import IdentificationError, ModelFileError, NotFittedError
from .fpe import effective_parameters, fpe
from .heldout import SearchSpace, Selection, free_run_errors, select_nnoe
from .marquardt import MarquardtResult, marquardt
from .metrics import fit_percent
from .nnoe import NNOE, clone
from .problems import nnoe_sensitivities
from .segments import Fold, Segment, make_folds
from .selection import FitSettings, SelectionProblem, StructureSelection, select_structure

__all__ = [
    "NNOE",
    "FitSettings",
    "Fold",
    "IdentificationError",
    "MarquardtResult",
    "ModelFileError",
    "NotFittedError",
    "SearchSpace",
    "Segment",
    "Selection",
    "SelectionProblem",
    "StructureSelection",
    "clone",
    "effective_parameters",
    "fit_percent",
    "fpe",
    "free_run_errors",
    "make_folds",
    "marquardt",
    "nnoe_sensitivities",
    "one_blas_thread",
    "select_nnoe",
    "select_structure",
]
