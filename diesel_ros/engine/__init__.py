"""The plant: a ROS-free virtual turbocharged Diesel engine standing in for the test bench.

The paper identified and controlled a real engine, which we do not have, so
:class:`VirtualEngine` simulates one: the published Sivertsson-Eriksson mean-value model
of a 6.7 L wastegated-turbo Diesel (docs/ENGINE.md), driven by the paper's single
input, the injection pump position T, plus our documented assumptions for what that model
lacks (pump map and governors, load, boost limiter, opacity, noise; see
:class:`EngineConfig`). It implements the :class:`Plant` protocol that the identified
neural model implements too, so nodes and experiments never care which plant is behind
the topics. :func:`fuel_mass_flow` and :func:`smoke_limited_pump_position` are the pump
map and the production smoke limiter that the neural plant and the classical baseline
build on.
"""

from diesel_ros.engine.params import EngineConfig, EngineConfigError, EngineError, EngineParams
from diesel_ros.engine.plant import Plant, PlantOutput
from diesel_ros.engine.pump import fuel_mass_flow, injected_fuel, smoke_limited_pump_position
from diesel_ros.engine.virtual import EngineInputError, SteadyStateError, VirtualEngine

__all__ = [
    "EngineConfig",
    "EngineConfigError",
    "EngineError",
    "EngineInputError",
    "EngineParams",
    "Plant",
    "PlantOutput",
    "SteadyStateError",
    "VirtualEngine",
    "fuel_mass_flow",
    "injected_fuel",
    "smoke_limited_pump_position",
]
