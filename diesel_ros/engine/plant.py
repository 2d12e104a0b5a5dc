"""The plant interface shared by the physics engine and the identified neural model.

The engine node drives either plant through this protocol, one sample period per call,
so nodes, recorder and experiments never care which one is behind the topics.
"""

from __future__ import annotations

from dataclasses import astuple, dataclass, fields
from typing import Protocol


@dataclass(frozen=True)
class PlantOutput:
    """One sample of the engine outputs, in the units of INTERFACE.md."""

    speed: float  #: R, rpm
    intake_pressure: float  #: P (absolute), kPa
    airflow: float  #: inlet air mass flow, kg/s
    fuel_flow: float  #: injected fuel mass flow, kg/s
    opacity: float  #: Op at the opacimeter (delayed), %

    def as_dict(self) -> dict[str, float]:
        """Signal name -> value, names as in :mod:`diesel_ros.topics`."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def as_tuple(self) -> tuple[float, ...]:
        """The five values in field order, for arrays and hashing without the names."""
        return astuple(self)


class Plant(Protocol):
    """A sampled plant: ``reset`` gives sample 0, each ``step`` the next sample."""

    @property
    def sample_time(self) -> float:
        """Ts in seconds."""
        ...

    def reset(self, seed: int | None = None) -> PlantOutput:
        """Return to the initial operating point; returns the outputs of sample 0."""
        ...

    def step(self, pump_position: float) -> PlantOutput:
        """Hold ``pump_position`` (0..1) for one period; returns the next sample."""
        ...
