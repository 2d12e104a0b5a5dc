"""Builds the engine node's plant from its parameters: physics engine or neural model."""

from __future__ import annotations

from pathlib import Path

from diesel_ros.engine import EngineConfig, Plant, VirtualEngine
from diesel_ros.nodes.options import PlantKind
from diesel_ros.nodes.parameters import ParameterError


def build_plant(kind: PlantKind, model_dir: str, config: EngineConfig,
                compiled: bool = True) -> Plant:
    """``physics``: the virtual engine; ``neural``: the model identified into ``model_dir``.

    ``compiled``: the physics engine integrates compiled (lockstep, as fast as possible)
    or interpreted (realtime: same bits, a second less start-up without numba).

    The neural plant shares the sample time and initial pump position of ``config``; a
    missing or corrupt model directory is a parameter error with the loader's message.
    """
    if PlantKind(kind) is PlantKind.PHYSICS:
        return VirtualEngine(config, compiled=compiled)
    if not model_dir:
        raise ParameterError("plant:=neural needs model:=MODEL_DIR (from `diesel-ros identify`)")
    from diesel_ros.identification import NeuralEnginePlant, load_model
    from diesel_ros.nnsysid import IdentificationError

    try:
        model = load_model(Path(model_dir))
    except IdentificationError as exc:
        raise ParameterError(f"cannot load model '{model_dir}': {exc}") from exc
    return NeuralEnginePlant(model, config.sample_time, config.initial_pump_position)
