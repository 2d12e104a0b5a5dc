"""Save and load a NeuralController: safetensors for the arrays, JSON for the rest.

Both formats are data only, so loading a controller file never executes code (unlike
pickle or ``torch.load``). A directory holds ``weights.safetensors`` (``w``, ``P``) and
``controller.json`` (format tag, version, network and learning configuration, eta_Op,
pump limits, the direct model's delay it was trained with). Any problem surfaces as a
:class:`ControllerFileError` subclass naming the file.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .errors import (
    ControlError,
    ControllerFileNotFoundError,
    CorruptControllerFileError,
)
from .learning import LearningConfig
from .network import NetworkConfig

if TYPE_CHECKING:
    from .controller import NeuralController
    from .direct_model import DirectModel

FORMAT = "diesel_ros.control.NeuralController"
VERSION = 1
WEIGHTS_FILE = "weights.safetensors"
CONFIG_FILE = "controller.json"


def _json_safe(d: dict[str, Any]) -> dict[str, Any]:
    # JSON has no infinity: an unbounded guard is written as null.
    return {k: (None if isinstance(v, float) and math.isinf(v) else v) for k, v in d.items()}


def save_controller(controller: NeuralController, directory: str | Path) -> Path:
    """Write ``controller`` into ``directory`` (created if needed); returns the directory."""
    from safetensors.numpy import save_file

    path = Path(directory)
    path.mkdir(parents=True, exist_ok=True)
    cfg = controller.snapshot_config()
    meta = {
        "format": FORMAT,
        "version": VERSION,
        "network": asdict(cfg.network),
        "learning": _json_safe(asdict(cfg.learning)),
        "eta_op": cfg.eta_op,
        "pump_min": cfg.pump_min,
        "pump_max": cfg.pump_max,
        "learning_enabled": cfg.learning_enabled,
        "opacity_penalty": cfg.opacity_penalty,
        "delay": controller.delay,
        "n_weights": controller.net.n_weights,
    }
    save_file({"w": np.ascontiguousarray(controller.net.w),
               "P": np.ascontiguousarray(controller.P)}, str(path / WEIGHTS_FILE))
    (path / CONFIG_FILE).write_text(json.dumps(meta, indent=2) + "\n")
    return path


def _build(cls: type, data: Any, where: str) -> Any:
    if not isinstance(data, dict):
        raise CorruptControllerFileError(f"{where}: expected an object")
    names = {f.name for f in fields(cls)}
    unknown = set(data) - names
    if unknown:
        raise CorruptControllerFileError(f"{where}: unknown fields {sorted(unknown)}")
    kwargs = {k: (math.inf if v is None else v) for k, v in data.items()}
    try:
        return cls(**kwargs)
    except (ControlError, TypeError, ValueError) as exc:
        raise CorruptControllerFileError(f"{where}: {exc}") from None


def load_controller(directory: str | Path, direct_model: DirectModel) -> NeuralController:
    """Rebuild a controller saved by :func:`save_controller`, on ``direct_model``."""
    from safetensors import SafetensorError
    from safetensors.numpy import load_file

    from .controller import ControllerConfig, NeuralController

    path = Path(directory)
    cfg_path, w_path = path / CONFIG_FILE, path / WEIGHTS_FILE
    for p in (cfg_path, w_path):
        if not p.is_file():
            raise ControllerFileNotFoundError(f"controller file missing: {p}")
    try:
        meta = json.loads(cfg_path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise CorruptControllerFileError(f"{cfg_path}: not valid JSON ({exc})") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise CorruptControllerFileError(f"{cfg_path}: not a {FORMAT} file")
    if meta.get("version") != VERSION:
        raise CorruptControllerFileError(
            f"{cfg_path}: version {meta.get('version')!r}, this code reads {VERSION}"
        )
    try:
        config = ControllerConfig(
            network=_build(NetworkConfig, meta.get("network"), f"{cfg_path} network"),
            learning=_build(LearningConfig, meta.get("learning"), f"{cfg_path} learning"),
            eta_op=meta["eta_op"],
            pump_min=meta["pump_min"],
            pump_max=meta["pump_max"],
            learning_enabled=bool(meta["learning_enabled"]),
            opacity_penalty=meta.get("opacity_penalty", "two_sided"),
        )
    except KeyError as exc:
        raise CorruptControllerFileError(f"{cfg_path}: missing field {exc}") from None
    except ControlError as exc:
        if isinstance(exc, CorruptControllerFileError):
            raise
        raise CorruptControllerFileError(f"{cfg_path}: {exc}") from None
    try:
        arrays = load_file(str(w_path))
    except (SafetensorError, OSError, ValueError) as exc:
        raise CorruptControllerFileError(f"{w_path}: not a safetensors file ({exc})") from None
    if set(arrays) != {"w", "P"}:
        raise CorruptControllerFileError(
            f"{w_path}: expected tensors w and P, got {sorted(arrays)}"
        )
    if int(direct_model.delay) != meta.get("delay"):
        raise CorruptControllerFileError(
            f"{cfg_path}: trained with delay d={meta.get('delay')}, the model has "
            f"d={direct_model.delay}"
        )
    try:
        return NeuralController(direct_model, config, weights=arrays["w"].astype(float),
                                P=arrays["P"].astype(float))
    except ControlError as exc:
        raise CorruptControllerFileError(f"{w_path}: {exc}") from None
