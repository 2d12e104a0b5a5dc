"""The training settings every fit of this package shares, defined once.

The FPE selection (:class:`.selection.FitSettings`), the engine pipeline's options
(``diesel_ros.identification.IdentificationOptions``) and the deep model's settings
(``diesel_ros.fitting.deep.DeepSettings``) all train networks from random starts; each
used to repeat these fields with its own defaults, so a change of one default (or a
new field) had to be made three times and could silently differ. They derive from the
classes here instead: :class:`Seeded` (what every trainer needs) and
:class:`TrainingSettings` (how an NNOE is trained by Levenberg-Marquardt).
"""

from __future__ import annotations

from dataclasses import dataclass, fields, is_dataclass
from typing import Any, TypeVar

from .errors import IdentificationError

T = TypeVar("T", bound="Seeded")


@dataclass(frozen=True)
class Seeded:
    """The seed of the random starts: the same seed and data give the same model."""

    seed: int = 0

    def shared(self, cls: type[T], **extra: Any) -> T:
        """A ``cls`` carrying the fields of the settings class both derive from.

        E.g. ``options.shared(FitSettings)``: the engine options' training fields as the
        settings of one fit, with nothing listed twice. Only fields of a common base
        travel: a field of the same name defined separately on each (``hidden`` of a
        search space and of the deep model) means different things and is left alone.
        """
        common = [c for c in type(self).__mro__ if c in cls.__mro__ and is_dataclass(c)]
        names = {f.name for c in common for f in fields(c)}
        values = {name: getattr(self, name) for name in names}
        return cls(**{**values, **extra})


@dataclass(frozen=True)
class TrainingSettings(Seeded):
    """How one NNOE is trained: LM iterations, starts, weight decay, NARX start, tolerance."""

    weight_decay: float = 0.0
    restarts: int = 1
    max_iter: int = 100
    narx_iter: int = 50
    rel_tol: float = 1e-7

    def check_training(self, where: str = "settings") -> None:
        """Refuse values no fit can run with, naming the field.

        Raises:
            IdentificationError: a restart count below 1, negative iterations or decay.
        """
        for name in ("restarts",):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise IdentificationError(f"{where}.{name} must be an integer >= 1, got {value!r}")
        for name in ("max_iter", "narx_iter"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise IdentificationError(f"{where}.{name} must be an integer >= 0, got {value!r}")
        if not self.weight_decay >= 0:
            raise IdentificationError(f"{where}.weight_decay must be >= 0, got {self.weight_decay}")
