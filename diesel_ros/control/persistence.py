"""Save and load a NeuralController: the controller directory of :mod:`diesel_ros.fileformat`.

A directory holds ``controller.json`` (format, format_version, network and learning
configuration, eta_Op, pump limits, the direct model's delay it was trained with) and
``weights.safetensors`` (``w``, ``P`` and, when the header says ``"p_factor": true``,
``S``, the square-root factor of P = S S^T that the learning law updates; it is what
loading restores, so a resumed controller continues bit for bit). Files without ``S``
(written before the square-root form) load by factoring P. Both are data only, so
loading a controller never executes code from the files. Any problem surfaces as a
:class:`ControllerFileError` subclass naming the file. Files written before the format
was shared (format ``diesel_ros.control.NeuralController`` with a ``version`` key,
version 1) have the same layout and still load.

These are free functions rather than methods so that the controller knows nothing of
files: this module imports :mod:`.controller`, never the other way round.
"""

from __future__ import annotations

import math
from dataclasses import asdict, fields
from pathlib import Path
from typing import Any, TypeVar

from ..fileformat import FileFormat, read_header, read_tensors, write_directory
from .controller import ControllerConfig, NeuralController
from .direct_model import DirectModel
from .errors import ControlError, ControllerFileNotFoundError, CorruptControllerFileError
from .learning import LearningConfig
from .network import INPUT_SETS, ControllerNetwork, NetworkConfig

CONTROLLER_FORMAT = FileFormat(
    name="diesel_ros.controller",
    version=1,
    header_file="controller.json",
    error=CorruptControllerFileError,
    missing_error=ControllerFileNotFoundError,
    legacy=(("diesel_ros.control.NeuralController", "version"),),
)
CONFIG_FILE = CONTROLLER_FORMAT.header_file
WEIGHTS_FILE = CONTROLLER_FORMAT.weights_file

_Config = TypeVar("_Config", NetworkConfig, LearningConfig)


def save_controller(controller: NeuralController, directory: str | Path) -> Path:
    """Write ``controller``'s weights, P and live configuration into ``directory``.

    Args:
        controller: the controller, with its current eta_Op and learning switch.
        directory: created if needed; its two files are replaced.

    Returns:
        The directory.
    """
    cfg = controller.snapshot_config()
    header = {
        "network": asdict(cfg.network),
        "learning": asdict(cfg.learning),  # an unbounded guard (inf) is written as null
        "eta_op": cfg.eta_op,
        "pump_min": cfg.pump_min,
        "pump_max": cfg.pump_max,
        "learning_enabled": cfg.learning_enabled,
        "opacity_penalty": cfg.opacity_penalty,
        "delay": controller.delay,
        "n_weights": controller.net.n_weights,
        "p_factor": True,
    }
    tensors = {"w": controller.net.w, "P": controller.P, "S": controller.factor}
    return write_directory(CONTROLLER_FORMAT, directory, header, tensors)


def _build(cls: type[_Config], data: Any, where: str) -> _Config:
    """A config dataclass from its JSON object; null stands for infinity (no bound)."""
    if not isinstance(data, dict):
        raise CorruptControllerFileError(f"{where}: expected an object")
    unknown = set(data) - {f.name for f in fields(cls)}
    if unknown:
        raise CorruptControllerFileError(f"{where}: unknown fields {sorted(unknown)}")
    kwargs: dict[str, Any] = {k: (math.inf if v is None else v) for k, v in data.items()}
    if cls is LearningConfig:
        kwargs.setdefault("law", "paper")  # files from before the robust law used the paper's
        kwargs.setdefault("recurrent_cap", 0.0)  # and before the recurrent gradient, dU/dW
    if cls is NetworkConfig:  # files from before the smoothing read Op_hat itself
        kwargs.setdefault("opacity_smoothing", 0.0)
    defaults = cls()
    for name, value in kwargs.items():
        # the dataclasses trust their callers' types; a file is no such caller
        default = getattr(defaults, name)
        want: type | tuple[type, ...] = (
            bool if isinstance(default, bool) else int if isinstance(default, int)
            else (int, float) if isinstance(default, float) else type(default))
        if not isinstance(value, want) or (isinstance(value, bool) and want is not bool):
            raise CorruptControllerFileError(
                f"{where}: {name} must be {getattr(want, '__name__', 'a number')}, got {value!r}")
    try:
        return cls(**kwargs)
    except (ControlError, TypeError, ValueError) as exc:
        raise CorruptControllerFileError(f"{where}: {exc}") from None


def _config(meta: dict[str, Any], where: str) -> ControllerConfig:
    """The ControllerConfig stored in controller.json."""
    try:
        return ControllerConfig(
            network=_build(NetworkConfig, meta.get("network"), f"{where} network"),
            learning=_build(LearningConfig, meta.get("learning"), f"{where} learning"),
            eta_op=meta["eta_op"],
            pump_min=meta["pump_min"],
            pump_max=meta["pump_max"],
            learning_enabled=bool(meta["learning_enabled"]),
            opacity_penalty=meta.get("opacity_penalty", "two_sided"),
        )
    except KeyError as exc:
        raise CorruptControllerFileError(f"{where}: missing field {exc}") from None
    except CorruptControllerFileError:
        raise
    except (ControlError, TypeError) as exc:
        raise CorruptControllerFileError(f"{where}: {exc}") from None


def load_controller(directory: str | Path, direct_model: DirectModel) -> NeuralController:
    """Rebuild a controller saved by :func:`save_controller`, on ``direct_model``.

    Args:
        directory: the controller directory.
        direct_model: the model the controller runs on; its delay d must be the one the
            controller was trained with.

    Returns:
        The controller, with the saved weights, P and configuration.

    Raises:
        ControllerFileNotFoundError: the directory or one of its files is missing.
        CorruptControllerFileError: a file cannot be read back (JSON, format, version,
            fields, tensors, shapes), or the delay differs from the model's.
    """
    path = Path(directory)
    meta = read_header(CONTROLLER_FORMAT, path)
    where = str(path / CONFIG_FILE)
    config = _config(meta, where)
    if int(direct_model.delay) != meta.get("delay"):
        raise CorruptControllerFileError(
            f"{where}: trained with delay d={meta.get('delay')}, the model has "
            f"d={direct_model.delay}"
        )
    n = ControllerNetwork.weight_count(config.network.hidden,
                                       len(INPUT_SETS[config.network.inputs]))
    shapes = {"w": (n,), "P": (n, n)}
    if meta.get("p_factor"):
        shapes["S"] = (n, n)
    arrays = read_tensors(CONTROLLER_FORMAT, path, shapes)
    try:
        if "S" in arrays:
            return NeuralController(direct_model, config, weights=arrays["w"], S=arrays["S"])
        return NeuralController(direct_model, config, weights=arrays["w"], P=arrays["P"])
    except ControlError as exc:
        raise CorruptControllerFileError(f"{path / WEIGHTS_FILE}: {exc}") from None
