"""A hand-edited model.json is checked against its structures and weights, not ignored."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from diesel_ros.identification import load_model
from diesel_ros.nnsysid.errors import ModelFileError

DEFAULT = Path(__file__).resolve().parents[2] / "models" / "default"


def _edited(tmp_path: Path, edit) -> Path:
    model = tmp_path / "model"
    shutil.copytree(DEFAULT, model)
    doc = json.loads((model / "model.json").read_text())
    edit(doc)
    (model / "model.json").write_text(json.dumps(doc))
    return model


def _set(key, value):
    return lambda doc: doc.__setitem__(key, value)


def _set_sub(key, value):
    return lambda doc: doc["submodels"]["speed"].__setitem__(key, value)


@pytest.mark.parametrize(("edit", "needle"), [
    (_set("delay", -3), "'delay' is -3"),
    (_set("delay", 7), "'delay' is 7"),
    (_set("order", 1000), "'order' is 1000"),
    (_set("order", ["foo"]), "'order' is ['foo']"),
    (_set("n_cyl", 4), "'n_cyl' is 4"),
    (_set_sub("regressors", ["foo"]), "'regressors' is ['foo']"),
    (_set_sub("n_params", 3), "'n_params' is 3"),
    (_set_sub("inputs", ["foo"]), "speed"),
    (lambda doc: doc["submodels"]["speed"]["structure"].update(hidden=0), "bad structure"),
    (lambda doc: doc["submodels"]["speed"]["structure"].update(restarts=0), "restarts"),
])
def test_edited_values_are_refused(tmp_path: Path, edit, needle: str) -> None:
    with pytest.raises(ModelFileError, match=r"model\.json") as err:
        load_model(_edited(tmp_path, edit))
    assert needle in str(err.value)


def test_the_unedited_copy_loads(tmp_path: Path) -> None:
    assert load_model(_edited(tmp_path, lambda doc: None)).delay == 4
