"""Model files: ``model.json`` (structure, scaling, delay, versions) + ``weights.safetensors``.

safetensors holds only named arrays behind a JSON header, so loading it never runs code
from the file (unlike pickle or ``torch.load``). Every check a corrupt or foreign file
could fail is made here, with a :class:`ModelFileError` that names the file and the
problem, so the engine node and the CLI can print it as is.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from .. import __version__
from .engine_model import SIGNALS, DieselEngineModel, SubModel
from .errors import IdentificationError, ModelFileError
from .nnoe import NNOE

FORMAT = "diesel_ros.identification.model"
FORMAT_VERSION = 1
MODEL_JSON = "model.json"
WEIGHTS = "weights.safetensors"


def _weights_key(output: str, part: str) -> str:
    return f"{output}.{part}"


def _finite_or_none(value: Any) -> float | None:
    """JSON has no inf/NaN: an FPE that is not finite (p >~ N) is stored as null."""
    return float(value) if isinstance(value, (int, float)) and math.isfinite(value) else None


def save_model(model: DieselEngineModel, directory: Path | str) -> Path:
    """Write ``model`` into ``directory`` (created if needed); returns the directory."""
    from safetensors.numpy import save_file

    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    tensors: dict[str, np.ndarray] = {}
    subs: dict[str, Any] = {}
    for name, sub in model.submodels.items():
        net = sub.net
        net._check_fitted()
        tensors[_weights_key(name, "W1")] = np.ascontiguousarray(net.weights_["W1"])
        tensors[_weights_key(name, "w2")] = np.ascontiguousarray(net.weights_["w2"])
        sc = net.scaling_
        subs[name] = {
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
            "fpe": _finite_or_none(getattr(net, "fpe_", None)),
        }
    doc = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "diesel_ros_version": __version__,
        "numpy_version": np.__version__,
        "sample_time": model.sample_time,
        "delay": model.delay if "opacity" in model.submodels else None,
        "u_f_max_mg": model.u_f_max_mg,
        "n_cyl": 6,
        "order": model.order,
        "signal_ranges": {k: list(v) for k, v in model.signal_ranges.items()},
        "submodels": subs,
        "weights_file": WEIGHTS,
        "info": model.info,
    }
    save_file(tensors, str(directory / WEIGHTS), metadata={"format": FORMAT})
    (directory / MODEL_JSON).write_text(json.dumps(doc, indent=2, allow_nan=False) + "\n")
    return directory


def _need(doc: dict[str, Any], key: str, kind: type | tuple[type, ...], where: str) -> Any:
    if key not in doc:
        raise ModelFileError(f"{where}: missing key {key!r}")
    value = doc[key]
    if not isinstance(value, kind) or (isinstance(value, bool) and kind is not bool):
        raise ModelFileError(f"{where}: {key!r} has the wrong type ({type(value).__name__})")
    return value


def _finite_list(value: Any, n: int, what: str, where: str, positive: bool = False) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ModelFileError(f"{where}: {what} is not a list of numbers") from None
    if arr.size != n or not np.all(np.isfinite(arr)) or (positive and np.any(arr <= 0)):
        raise ModelFileError(
            f"{where}: {what} must be {n} finite{' positive' if positive else ''} numbers"
        )
    return arr


def load_model(directory: Path | str) -> DieselEngineModel:
    """Read a model written by :func:`save_model`.

    Raises:
        ModelFileError: a file is missing, not valid JSON/safetensors, has missing keys,
            wrong shapes, non-finite weights, or comes from another format version.
    """
    directory = Path(directory)
    json_path = directory / MODEL_JSON
    if not directory.is_dir():
        raise ModelFileError(f"{directory}: model directory not found")
    if not json_path.is_file():
        raise ModelFileError(f"{json_path}: missing (is {directory} a model directory?)")
    where = str(json_path)
    try:
        doc = json.loads(json_path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ModelFileError(f"{where}: not valid JSON ({exc})") from None
    if not isinstance(doc, dict):
        raise ModelFileError(f"{where}: expected a JSON object at the top level")
    if doc.get("format") != FORMAT:
        raise ModelFileError(f"{where}: not a diesel_ros model file (format {doc.get('format')!r})")
    version = doc.get("format_version")
    if version != FORMAT_VERSION:
        raise ModelFileError(
            f"{where}: model format version {version!r}, this diesel_ros reads version "
            f"{FORMAT_VERSION}; identify the model again with this version"
        )
    sample_time = _need(doc, "sample_time", (int, float), where)
    if not (math.isfinite(sample_time) and sample_time > 0):
        raise ModelFileError(f"{where}: sample_time must be a positive number")
    u_f_max = doc.get("u_f_max_mg")
    if u_f_max is not None and (not isinstance(u_f_max, (int, float)) or not u_f_max > 0):
        raise ModelFileError(f"{where}: u_f_max_mg must be a positive number or null")
    subs_doc = _need(doc, "submodels", dict, where)
    if not subs_doc:
        raise ModelFileError(f"{where}: no sub-models")
    ranges_doc = doc.get("signal_ranges", {})
    if not isinstance(ranges_doc, dict):
        raise ModelFileError(f"{where}: signal_ranges must be an object")
    ranges = {}
    for name, pair in ranges_doc.items():
        lo, hi = _finite_list(pair, 2, f"signal_ranges[{name!r}]", where)
        if not lo <= hi:
            raise ModelFileError(f"{where}: signal_ranges[{name!r}] has min > max")
        ranges[name] = (float(lo), float(hi))

    weights_path = directory / str(doc.get("weights_file", WEIGHTS))
    if not weights_path.is_file():
        raise ModelFileError(f"{weights_path}: missing weights file")
    try:
        from safetensors import SafetensorError
        from safetensors.numpy import load_file

        tensors = load_file(str(weights_path))
    except (SafetensorError, OSError, ValueError) as exc:
        raise ModelFileError(f"{weights_path}: not a valid safetensors file ({exc})") from None

    submodels = []
    for name, sd in subs_doc.items():
        w = f"{where}: sub-model {name!r}"
        if name not in SIGNALS or not isinstance(sd, dict):
            raise ModelFileError(f"{w}: unknown signal or not an object")
        inputs = _need(sd, "inputs", list, w)
        st = _need(sd, "structure", dict, w)
        sc = _need(sd, "scaling", dict, w)
        try:
            net = NNOE(
                _need(st, "na", int, w),
                _need(st, "nb", list, w),
                _need(st, "nk", list, w),
                _need(st, "hidden", int, w),
                float(st.get("weight_decay", 0.0)),
                int(st.get("seed", 0)),
                restarts=int(st.get("restarts", 1)),
                init=str(st.get("init", "narx")),
                narx_iter=int(st.get("narx_iter", 50)),
                rel_tol=float(st.get("rel_tol", 1e-7)),
            )
        except (IdentificationError, TypeError, ValueError) as exc:
            raise ModelFileError(f"{w}: bad structure ({exc})") from None
        n_u = net.n_inputs
        scaling = {
            "y_mean": _finite_list(sc.get("y_mean"), 1, "scaling.y_mean", w).reshape(()),
            "y_std": _finite_list(sc.get("y_std"), 1, "scaling.y_std", w, True).reshape(()),
            "u_mean": _finite_list(sc.get("u_mean"), n_u, "scaling.u_mean", w),
            "u_std": _finite_list(sc.get("u_std"), n_u, "scaling.u_std", w, True),
        }
        parts = []
        for part, shape in (("W1", (net.hidden, net.n_regressors + 1)), ("w2", (net.hidden + 1,))):
            key = _weights_key(name, part)
            if key not in tensors:
                raise ModelFileError(f"{weights_path}: missing tensor {key!r}")
            arr = np.asarray(tensors[key], dtype=float)
            if arr.shape != shape:
                raise ModelFileError(
                    f"{weights_path}: tensor {key!r} has shape {arr.shape}, the structure in "
                    f"{MODEL_JSON} needs {shape}"
                )
            if not np.all(np.isfinite(arr)):
                raise ModelFileError(f"{weights_path}: tensor {key!r} holds NaN or inf values")
            parts.append(arr.ravel())
        net.set_weights(np.concatenate(parts), scaling)
        fpe = sd.get("fpe")
        if isinstance(fpe, (int, float)) and not isinstance(fpe, bool):
            net.fpe_ = float(fpe)
        try:
            submodels.append(SubModel(name, tuple(str(s) for s in inputs), net))
        except IdentificationError as exc:
            raise ModelFileError(f"{w}: {exc}") from None
    try:
        return DieselEngineModel(
            submodels,
            float(sample_time),
            u_f_max_mg=None if u_f_max is None else float(u_f_max),
            signal_ranges=ranges,
            info=doc.get("info") if isinstance(doc.get("info"), dict) else {},
        )
    except IdentificationError as exc:
        raise ModelFileError(f"{where}: {exc}") from None
