"""What the launch files need from Python: launch-argument strings to loop specs.

Kept here, not in the launch files, so that the tests (which run without ros2 launch)
check the very code ``ros2 launch`` runs, and so that a launch argument means the same as
the ``diesel-ros loop`` option of the same name.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

from diesel_ros.system.loop import DEFAULT_DELAY, LoopSpec, model_timing

__all__ = ["LaunchArgumentError", "closed_loop_spec", "default_model", "parse_bool"]


class LaunchArgumentError(ValueError):
    """A launch argument has a value the loop cannot run with."""


def default_model() -> Path:
    """The identified model shipped in the package (share/diesel_ros/models/default)."""
    from ament_index_python.packages import get_package_share_directory

    return Path(get_package_share_directory("diesel_ros")) / "models" / "default"


def parse_bool(name: str, text: str) -> bool:
    """A launch boolean: true/false (any case), 1/0."""
    value = text.strip().lower()
    if value in ("true", "1"):
        return True
    if value in ("false", "0"):
        return False
    raise LaunchArgumentError(f"{name} must be true or false, got {text!r}")


def _choice(name: str, text: str, choices: tuple[str, ...]) -> str:
    if text not in choices:
        raise LaunchArgumentError(f"{name} must be one of {list(choices)}, got {text!r}")
    return text


def _eta(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value) or value < 0:
        raise LaunchArgumentError(f"eta_op must be a finite number >= 0, got {text!r}")
    return value


def closed_loop_spec(values: dict[str, str]) -> LoopSpec:
    """The :class:`LoopSpec` of closed_loop.launch.py's argument values (all strings)."""
    controller = _choice("controller", values["controller"], ("neural", "baseline"))
    plant = _choice("plant", values["plant"], ("physics", "neural"))
    model: Path | None = Path(values["model"]) if values["model"] else default_model()
    needs_model = controller == "neural" or plant == "neural"
    if model is not None and not (model / "model.json").is_file():
        if needs_model:
            raise LaunchArgumentError(f"model {model} is not a model directory (no model.json)")
        model = None
    delay, sample_time = model_timing(model) if model is not None else (DEFAULT_DELAY, 0.1)
    return LoopSpec(
        controller=controller, plant=plant, model=model,
        mode=_choice("mode", values["mode"], ("realtime", "lockstep")),
        eta_op=_eta(values["eta_op"]), learning=parse_bool("learning", values["learning"]),
        weights=Path(values["weights"]) if values["weights"] else None,
        save_weights=Path(values["save_weights"]) if values["save_weights"] else None,
        profile_file=values["profile"], repeat=parse_bool("repeat", values["repeat"]),
        bag=Path(values["bag"] or time.strftime("rosbag2_%Y_%m_%d-%H_%M_%S")), delay=delay, sample_time=sample_time, start_delay=0.5)
