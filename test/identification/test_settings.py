"""The training fields are defined once (nnsysid.settings) and shared by every trainer."""

from __future__ import annotations

import inspect
from dataclasses import fields

import pytest

from diesel_ros.fitting.deep import DeepSettings
from diesel_ros.identification import IdentificationError, IdentificationOptions
from diesel_ros.nnsysid import SearchSpace
from diesel_ros.nnsysid.selection import FitSettings
from diesel_ros.nnsysid.settings import Seeded, TrainingSettings

TRAINING = {f.name for f in fields(TrainingSettings)}


@pytest.mark.parametrize("cls", [FitSettings, IdentificationOptions, DeepSettings, SearchSpace])
def test_no_trainer_declares_a_shared_field_again(cls: type) -> None:
    """Each shared field is declared on the base only (one default, one docstring);
    IdentificationOptions overrides one default (max_iter 200), which is still the base's
    field."""
    base = TrainingSettings if issubclass(cls, TrainingSettings) else Seeded
    assert issubclass(cls, base)
    own = set(inspect.get_annotations(cls))
    shared = {f.name for f in fields(base)}
    assert own & shared <= {"max_iter"}, own & shared


def test_engine_options_give_the_fit_settings_of_their_training_fields() -> None:
    opts = IdentificationOptions(seed=4, max_iter=7, restarts=2, narx_iter=3,
                                 weight_decay=0.5, rel_tol=1e-5)
    fit = opts.shared(FitSettings)
    assert {n: getattr(fit, n) for n in TRAINING} == {n: getattr(opts, n) for n in TRAINING}
    assert IdentificationOptions().max_iter == 200 and FitSettings().max_iter == 100


def test_only_fields_of_a_common_base_travel() -> None:
    """A search space's ``hidden`` (NNOE units, None: search) is not the deep model's
    ``hidden`` (its layer width): only the seed, their common field, goes across."""
    deep = SearchSpace(seed=5, hidden=3).shared(DeepSettings)
    assert deep.seed == 5 and deep.hidden == DeepSettings().hidden


def test_bad_training_fields_are_named() -> None:
    for change, message in (({"restarts": 0}, "options.restarts must be an integer >= 1"),
                            ({"max_iter": -1}, "options.max_iter must be an integer >= 0"),
                            ({"weight_decay": -1.0}, "options.weight_decay must be >= 0")):
        with pytest.raises(IdentificationError, match=message):
            IdentificationOptions(**change)
