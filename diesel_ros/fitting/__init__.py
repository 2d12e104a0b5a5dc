"""``diesel-ros fit``: one MISO model of any system, from CSV files or bags (ROS-free).

:func:`load_experiments` reads the records (:class:`Experiment`); :func:`fit_model` fits
an NNOE chosen by held-out free-run error (from :mod:`diesel_ros.nnsysid`), a torch deep
state-space model (:mod:`.deep`, torch imported only there), or both and keeps the better;
:func:`save_model_dir` / :func:`load_model_dir` keep the result as a
``diesel_ros.generic_model`` directory. Nothing here knows about the Diesel engine.
"""

from .dataset import DataError, Experiment, load_experiment, load_experiments
from .generic import FittedModel, fit_model, load_model_dir, metrics, save_model_dir

__all__ = [
    "DataError",
    "Experiment",
    "FittedModel",
    "fit_model",
    "load_experiment",
    "load_experiments",
    "load_model_dir",
    "metrics",
    "save_model_dir",
]
