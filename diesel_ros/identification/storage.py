"""Model files: ``model.json`` (structure, scaling, delay, versions) + ``weights.safetensors``.

The directory layout, the header's identity (``format``, ``format_version``) and the
tensor checks are :mod:`diesel_ros.fileformat`'s, shared with the controller files;
loading never runs code from the files. What is specific to a model is checked here:
the sub-models' structures, scalings and the tensors they imply. Every problem raises a
:class:`ModelFileError` that names the file and the problem, so the engine node and the
CLI can print it as is. Files written before the format was shared (format
``diesel_ros.identification.model``, version 1) have the same layout and still load.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .. import __version__
from ..fileformat import FileFormat, read_header, read_tensors, write_directory
from ..nnsysid.errors import IdentificationError, ModelFileError
from ..nnsysid.nnoe import NNOE
from .engine_model import N_CYL, SIGNALS, DieselEngineModel, SubModel

MODEL_FORMAT = FileFormat(
    name="diesel_ros.model",
    version=1,
    header_file="model.json",
    error=ModelFileError,
    legacy=(("diesel_ros.identification.model", "format_version"),),
)
MODEL_JSON = MODEL_FORMAT.header_file
WEIGHTS = MODEL_FORMAT.weights_file


def _weights_key(output: str, part: str) -> str:
    return f"{output}.{part}"


def _weight_shapes(output: str, net: NNOE) -> dict[str, tuple[int, ...]]:
    """The tensors of one sub-model: hidden layer (bias last column), output layer."""
    return {
        _weights_key(output, "W1"): (net.hidden, net.n_regressors + 1),
        _weights_key(output, "w2"): (net.hidden + 1,),
    }


def _submodel_header(sub: SubModel) -> dict[str, Any]:
    """What model.json says about one sub-model (its weights go to the tensors)."""
    net = sub.net
    sc = net.scaling_
    return {
        "inputs": list(sub.inputs),
        "regressors": sub.regressor_names(),
        "structure": net.structure(),
        "n_params": net.n_params,
        "scaling": {
            "y_mean": float(sc["y_mean"]),
            "y_std": float(sc["y_std"]),
            "u_mean": [float(v) for v in sc["u_mean"]],
            "u_std": [float(v) for v in sc["u_std"]],
        },
        "fpe": getattr(net, "fpe_", None),
    }


def save_model(model: DieselEngineModel, directory: Path | str) -> Path:
    """Write ``model`` into ``directory`` (created if needed).

    Args:
        model: a model whose sub-models all have weights.
        directory: the model directory; its model.json and weights are replaced.

    Returns:
        The directory.
    """
    tensors: dict[str, np.ndarray] = {}
    subs: dict[str, Any] = {}
    for name, sub in model.submodels.items():
        sub.net.check_fitted()
        tensors[_weights_key(name, "W1")] = sub.net.weights_["W1"]
        tensors[_weights_key(name, "w2")] = sub.net.weights_["w2"]
        subs[name] = _submodel_header(sub)
    header = {
        "diesel_ros_version": __version__,
        "numpy_version": np.__version__,
        "sample_time": model.sample_time,
        "delay": model.delay if "opacity" in model.submodels else None,
        "u_f_max_mg": model.u_f_max_mg,
        "n_cyl": N_CYL,
        "order": model.order,
        "signal_ranges": {k: list(v) for k, v in model.signal_ranges.items()},
        "submodels": subs,
        "info": model.info,
    }
    return write_directory(MODEL_FORMAT, directory, header, tensors)


def _need(doc: dict[str, Any], key: str, kind: type | tuple[type, ...], where: str) -> Any:
    """``doc[key]``, refused when absent or not of ``kind`` (a bool is not a number)."""
    if key not in doc:
        raise ModelFileError(f"{where}: missing key {key!r}")
    value = doc[key]
    if not isinstance(value, kind) or (isinstance(value, bool) and kind is not bool):
        raise ModelFileError(f"{where}: {key!r} has the wrong type ({type(value).__name__})")
    return value


def _finite_list(value: Any, n: int, what: str, where: str, positive: bool = False) -> np.ndarray:
    """``value`` as ``n`` finite (and, if asked, positive) floats, or a ModelFileError."""
    try:
        arr = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ModelFileError(f"{where}: {what} is not a list of numbers") from None
    if arr.size != n or not np.all(np.isfinite(arr)) or (positive and np.any(arr <= 0)):
        raise ModelFileError(
            f"{where}: {what} must be {n} finite{' positive' if positive else ''} numbers"
        )
    return arr


def _sample_time(doc: dict[str, Any], where: str) -> float:
    value = _need(doc, "sample_time", (int, float), where)
    if not (math.isfinite(value) and value > 0):
        raise ModelFileError(f"{where}: sample_time must be a positive number")
    return float(value)


def _u_f_max(doc: dict[str, Any], where: str) -> float | None:
    value = doc.get("u_f_max_mg")
    if value is not None and (not isinstance(value, (int, float)) or not value > 0):
        raise ModelFileError(f"{where}: u_f_max_mg must be a positive number or null")
    return None if value is None else float(value)


def _signal_ranges(doc: dict[str, Any], where: str) -> dict[str, tuple[float, float]]:
    ranges_doc = doc.get("signal_ranges", {})
    if not isinstance(ranges_doc, dict):
        raise ModelFileError(f"{where}: signal_ranges must be an object")
    ranges = {}
    for name, pair in ranges_doc.items():
        lo, hi = _finite_list(pair, 2, f"signal_ranges[{name!r}]", where)
        if not lo <= hi:
            raise ModelFileError(f"{where}: signal_ranges[{name!r}] has min > max")
        ranges[name] = (float(lo), float(hi))
    return ranges


def _network(st: dict[str, Any], where: str) -> NNOE:
    """An untrained NNOE of the structure stored in model.json."""
    try:
        return NNOE(
            _need(st, "na", int, where),
            _need(st, "nb", list, where),
            _need(st, "nk", list, where),
            _need(st, "hidden", int, where),
            float(st.get("weight_decay", 0.0)),
            int(st.get("seed", 0)),
            restarts=int(st.get("restarts", 1)),
            init=str(st.get("init", "narx")),
            narx_iter=int(st.get("narx_iter", 50)),
            rel_tol=float(st.get("rel_tol", 1e-7)),
            # files from before screening were trained without it: 0 repeats that training
            screen_iter=int(st.get("screen_iter", 0)),
        ).validate()
    except (IdentificationError, TypeError, ValueError) as exc:
        raise ModelFileError(f"{where}: bad structure ({exc})") from None


def _scaling(sc: dict[str, Any], n_inputs: int, where: str) -> dict[str, np.ndarray]:
    """The normalisation of one sub-model; standard deviations must be positive."""
    return {
        "y_mean": _finite_list(sc.get("y_mean"), 1, "scaling.y_mean", where).reshape(()),
        "y_std": _finite_list(sc.get("y_std"), 1, "scaling.y_std", where, True).reshape(()),
        "u_mean": _finite_list(sc.get("u_mean"), n_inputs, "scaling.u_mean", where),
        "u_std": _finite_list(sc.get("u_std"), n_inputs, "scaling.u_std", where, True),
    }


@dataclass
class _StoredSubModel:
    """One sub-model read from model.json, waiting for its tensors."""

    sub: SubModel
    scaling: dict[str, np.ndarray]
    fpe: float | None


def _stored_submodel(name: str, sd: Any, where: str) -> _StoredSubModel:
    """Parse and check the model.json entry of sub-model ``name``."""
    w = f"{where}: sub-model {name!r}"
    if name not in SIGNALS or not isinstance(sd, dict):
        raise ModelFileError(f"{w}: unknown signal or not an object")
    inputs = _need(sd, "inputs", list, w)
    net = _network(_need(sd, "structure", dict, w), w)
    scaling = _scaling(_need(sd, "scaling", dict, w), net.n_inputs, w)
    fpe = sd.get("fpe")
    try:
        sub = SubModel(name, tuple(str(s) for s in inputs), net)
    except IdentificationError as exc:
        raise ModelFileError(f"{w}: {exc}") from None
    if not isinstance(fpe, (int, float)) or isinstance(fpe, bool):
        fpe = None  # not stored, or not finite when it was written (null)
    return _StoredSubModel(sub, scaling, None if fpe is None else float(fpe))


def load_model(directory: Path | str) -> DieselEngineModel:
    """Read a model written by :func:`save_model`.

    Args:
        directory: the model directory.

    Returns:
        The model, its sub-models ready to simulate.

    Raises:
        ModelFileError: a file is missing, not valid JSON/safetensors, has missing keys,
            wrong shapes, non-finite weights, or comes from another format version.
    """
    doc = read_header(MODEL_FORMAT, directory)
    where = str(Path(directory) / MODEL_JSON)
    sample_time = _sample_time(doc, where)
    u_f_max = _u_f_max(doc, where)
    subs_doc = _need(doc, "submodels", dict, where)
    if not subs_doc:
        raise ModelFileError(f"{where}: no sub-models")
    ranges = _signal_ranges(doc, where)
    stored = [_stored_submodel(name, sd, where) for name, sd in subs_doc.items()]
    shapes = {k: v for s in stored for k, v in _weight_shapes(s.sub.output, s.sub.net).items()}
    tensors = read_tensors(MODEL_FORMAT, directory, shapes)
    for s in stored:
        keys = _weight_shapes(s.sub.output, s.sub.net)
        s.sub.net.set_weights(np.concatenate([tensors[k].ravel() for k in keys]), s.scaling)
        if s.fpe is not None:
            s.sub.net.fpe_ = s.fpe
    try:
        model = DieselEngineModel(
            [s.sub for s in stored],
            sample_time,
            u_f_max_mg=u_f_max,
            signal_ranges=ranges,
            info=doc.get("info") if isinstance(doc.get("info"), dict) else {},
        )
    except IdentificationError as exc:
        raise ModelFileError(f"{where}: {exc}") from None
    _check_derived(doc, model, where)
    return model


def _check_derived(doc: dict[str, Any], model: DieselEngineModel, where: str) -> None:
    """Refuse stated values that disagree with what the structures and weights imply.

    ``delay``, ``order``, ``n_cyl`` and each sub-model's ``regressors`` and ``n_params``
    are written for the reader's benefit and follow from the structures; a file edited
    by hand (``delay: -3``, ``order: ["foo"]``) would otherwise load with the edit
    silently ignored. Keys a file does not have are not required.
    """
    derived: dict[str, Any] = {
        "delay": model.delay if "opacity" in model.submodels else None,
        "order": list(model.order),
        "n_cyl": N_CYL,
    }
    for key, expected in derived.items():
        if key in doc and doc[key] != expected:
            raise ModelFileError(f"{where}: {key!r} is {doc[key]!r}, but the sub-models' "
                                 f"structures give {expected!r}")
    for name, sub in model.submodels.items():
        sd = doc["submodels"][name]
        for key, expected in (("regressors", sub.regressor_names()),
                              ("n_params", sub.net.n_params)):
            if key in sd and sd[key] != expected:
                raise ModelFileError(f"{where}: sub-model {name!r}: {key!r} is {sd[key]!r}, "
                                     f"but its structure gives {expected!r}")
