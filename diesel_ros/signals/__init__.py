"""Input signals: identification excitation (APRBS, PRBS, steps, chirp) and references.

``excitation`` makes the pump-position sequences that identification needs (paper
section 2); ``reference`` the speed reference and opacity constraint that the controller
tracks (section 3.2). Both are defined sample by sample on the k*Ts grid and seeded.
"""

from diesel_ros.signals.excitation import ExcitationError, ExcitationGenerator, make_excitation
from diesel_ros.signals.reference import ProfileError, ReferenceProfile, acceleration_profile

__all__ = [
    "ExcitationError",
    "ExcitationGenerator",
    "ProfileError",
    "ReferenceProfile",
    "acceleration_profile",
    "make_excitation",
]
