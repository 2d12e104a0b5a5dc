"""The shared on-disk format: JSON header + safetensors, every check it makes, json_safe."""

from __future__ import annotations

import json
import math
import pickle
from pathlib import Path

import numpy as np
import pytest

from diesel_ros.fileformat import (
    FileFormat,
    FileFormatError,
    json_safe,
    read_header,
    read_tensors,
    write_directory,
)


class ThingError(FileFormatError):
    """The error of the test format."""


class ThingMissingError(ThingError, FileNotFoundError):
    """A missing file of the test format."""


FMT = FileFormat(
    name="diesel_ros.thing",
    version=2,
    header_file="thing.json",
    error=ThingError,
    missing_error=ThingMissingError,
    legacy=(("diesel_ros.old_thing", "version"),),
)
SHAPES = {"a": (2, 3), "b": (4,)}


@pytest.fixture
def saved(tmp_path: Path) -> Path:
    tensors = {"a": np.arange(6.0).reshape(2, 3), "b": np.array([1.0, -2.0, 0.5, 3.0])}
    return write_directory(FMT, tmp_path / "thing", {"size": 3, "limit": math.inf}, tensors)


def _edit_header(path: Path, change) -> None:
    doc = json.loads((path / "thing.json").read_text())
    change(doc)
    (path / "thing.json").write_text(json.dumps(doc))


def test_json_safe_gives_strict_json():
    value = {
        1: (np.float64(1.5), np.int64(3), np.bool_(True)),
        "bad": [math.inf, -math.inf, math.nan, np.float32("nan")],
        "array": np.array([[1.0, np.inf]]),
        "plain": ["x", None, 2, False],
    }
    out = json_safe(value)
    assert out == {
        "1": [1.5, 3, True],
        "bad": [None, None, None, None],
        "array": [[1.0, None]],
        "plain": ["x", None, 2, False],
    }
    assert json.loads(json.dumps(out, allow_nan=False)) == out
    assert type(out["1"][0]) is float and type(out["1"][1]) is int
    assert type(out["1"][2]) is bool


def test_round_trip_and_header_identity(saved: Path):
    doc = read_header(FMT, saved)
    assert list(doc)[:2] == ["format", "format_version"]
    assert doc == {"format": "diesel_ros.thing", "format_version": 2, "size": 3, "limit": None}
    tensors = read_tensors(FMT, saved, SHAPES)
    np.testing.assert_array_equal(tensors["a"], np.arange(6.0).reshape(2, 3))
    assert tensors["b"].dtype == np.float64 and tensors["b"][1] == -2.0


def test_missing_directory_and_files_raise_the_missing_error(saved: Path, tmp_path: Path):
    with pytest.raises(ThingMissingError, match="directory not found"):
        read_header(FMT, tmp_path / "nowhere")
    (saved / "weights.safetensors").unlink()
    with pytest.raises(ThingMissingError, match=r"weights\.safetensors"):
        read_tensors(FMT, saved, SHAPES)
    (saved / "thing.json").unlink()
    with pytest.raises(ThingMissingError, match=r"thing\.json"):
        read_header(FMT, saved)


@pytest.mark.parametrize(
    "text, match",
    [
        ("{not json", "not valid JSON"),
        ("[1, 2]", "JSON object"),
        (json.dumps({"format": "pickle", "format_version": 2}), "not a diesel_ros.thing file"),
        (json.dumps({"format_version": 2}), "format None"),
        (json.dumps({"format": "diesel_ros.thing", "format_version": 3}), "version 3"),
        (json.dumps({"format": "diesel_ros.thing", "format_version": True}), "version True"),
        (json.dumps({"format": "diesel_ros.thing"}), "version None"),
        (json.dumps({"format": "diesel_ros.old_thing", "format_version": 2}), "version None"),
    ],
)
def test_bad_headers_are_refused_with_the_file_named(saved: Path, text: str, match: str):
    (saved / "thing.json").write_text(text)
    with pytest.raises(ThingError, match=match) as info:
        read_header(FMT, saved)
    assert str(saved / "thing.json") in str(info.value)
    assert not isinstance(info.value, FileNotFoundError)


def test_an_older_writer_of_the_same_layout_is_read(saved: Path):
    _edit_header(saved, lambda d: (d.pop("format_version"),
                                   d.update(format="diesel_ros.old_thing", version=2)))
    assert read_header(FMT, saved)["size"] == 3


@pytest.mark.parametrize(
    "shapes, match",
    [
        ({"a": (2, 3)}, r"unexpected tensor\(s\) 'b'"),
        ({**SHAPES, "c": (1,)}, r"missing tensor\(s\) 'c'"),
        ({"a": (3, 2), "b": (4,)}, r"'a' has shape \(2, 3\), the structure in thing\.json"),
    ],
)
def test_tensors_must_be_exactly_what_the_header_implies(saved: Path, shapes, match):
    with pytest.raises(ThingError, match=match):
        read_tensors(FMT, saved, shapes)


def test_non_finite_or_corrupt_tensors_are_refused(saved: Path):
    from safetensors.numpy import save_file

    save_file({"a": np.full((2, 3), np.nan), "b": np.zeros(4)}, str(saved / "weights.safetensors"))
    with pytest.raises(ThingError, match="NaN or infinite"):
        read_tensors(FMT, saved, SHAPES)
    (saved / "weights.safetensors").write_bytes(b"\x00garbage" * 10)
    with pytest.raises(ThingError, match="not a valid safetensors"):
        read_tensors(FMT, saved, SHAPES)


class _Payload:
    """Unpickling this would create a file: the proof that nothing is unpickled."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (Path.touch, (self.marker,))


def test_loading_never_runs_code_from_the_files(saved: Path, tmp_path: Path):
    marker = tmp_path / "executed"
    (saved / "weights.safetensors").write_bytes(pickle.dumps({"a": _Payload(marker)}))
    with pytest.raises(ThingError):
        read_tensors(FMT, saved, SHAPES)
    assert not marker.exists()


def test_writing_refuses_nothing_json_cannot_hold(tmp_path: Path):
    path = write_directory(FMT, tmp_path / "t", {"x": (np.float64(math.nan), 1)}, {})
    assert json.loads((path / "thing.json").read_text())["x"] == [None, 1]
    assert read_tensors(FMT, path, {}) == {}
