"""Model and controller directories with mutated JSON headers and tensors.

Four real directories are the seeds: the engine model shipped in ``models/default``, a
``diesel-ros fit`` model of each kind (nnoe, deep) and a controller saved on the shipped
model. Each case edits one of them (the JSON decoded and edited, or its bytes, or the
safetensors bytes) and loads it: the load gives a model or one
:class:`~diesel_ros.fileformat.FileFormatError` (``ModelFileError``,
``CorruptControllerFileError``, ...), never another exception, never a hang, and never
writes into the directory.
"""

from __future__ import annotations

import importlib.util
import json
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fuzzing import case_limits, examples, mutated_bytes, mutated_json
from hypothesis import given
from hypothesis import strategies as st

from diesel_ros.fileformat import WEIGHTS_FILE, FileFormatError

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = ROOT / "models" / "default"
#: the deep model needs the ``.[deep]`` extra (torch); without it its cases are left out
HAVE_TORCH = importlib.util.find_spec("torch") is not None


def _generic(kind: str, directory: Path) -> Path:
    """A small ``diesel-ros fit`` model directory of ``kind`` with random weights."""
    from diesel_ros.fitting.generic import FittedModel, save_model_dir
    from diesel_ros.nnsysid.nnoe import NNOE

    scaling = {"u_mean": np.zeros(1), "u_std": np.ones(1), "y_mean": np.array(0.0),
               "y_std": np.array(1.0)}
    if kind == "nnoe":
        net: Any = NNOE(na=1, nb=[2], nk=[1], hidden=3)
        net.set_weights(np.random.default_rng(0).normal(size=net.n_params), scaling)
    else:
        from diesel_ros.fitting.deep import DeepModel, DeepSettings

        net = DeepModel(1, DeepSettings(n_lag=2, nx=2, hidden=4), scaling)
    return save_model_dir(FittedModel(kind, ["u"], "y", net, 0.5, {}, 0.1), directory)


def _controller(directory: Path) -> Path:
    from diesel_ros.control import save_controller
    from diesel_ros.control.controller import ControllerConfig, NeuralController
    from diesel_ros.control.direct_model import NeuralDirectModel
    from diesel_ros.identification import load_model

    controller = NeuralController(NeuralDirectModel(load_model(SHIPPED)), ControllerConfig())
    return save_controller(controller, directory)


@pytest.fixture(scope="module")
def seeds(tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple[Path, Callable[..., Any]]]:
    """kind -> (an intact directory of that kind, the function that loads it)."""
    from diesel_ros.control import load_controller
    from diesel_ros.control.direct_model import NeuralDirectModel
    from diesel_ros.fitting.generic import load_model_dir
    from diesel_ros.identification import load_model

    base = tmp_path_factory.mktemp("seeds")
    model = shutil.copytree(SHIPPED, base / "engine")
    direct = NeuralDirectModel(load_model(SHIPPED))
    kinds = {"engine": (model, load_model),
             "nnoe": (_generic("nnoe", base / "nnoe"), load_model_dir),
             "controller": (_controller(base / "controller"),
                            lambda d: load_controller(d, direct))}
    if HAVE_TORCH:
        kinds["deep"] = (_generic("deep", base / "deep"), load_model_dir)
    return kinds


KINDS = st.sampled_from([k for k in ("engine", "nnoe", "deep", "controller")
                         if HAVE_TORCH or k != "deep"])


def _header_name(directory: Path) -> str:
    return "controller.json" if (directory / "controller.json").exists() else "model.json"


def _case(tmp_path: Path, seed: Path) -> Path:
    case = tmp_path / "case"
    shutil.rmtree(case, ignore_errors=True)
    return shutil.copytree(seed, case)


def _load(loader: Callable[[Path], Any], case: Path) -> Any:
    """Load ``case``; a FileFormatError naming the directory is an answer too (None)."""
    before = {p.name: p.read_bytes() for p in case.iterdir()}
    with case_limits():
        try:
            loaded = loader(case)
        except FileFormatError as exc:
            assert str(case) in str(exc), exc  # the message names the directory or file
            loaded = None
    after = {p.name: p.read_bytes() for p in case.iterdir()}
    assert after == before, "loading changed the directory"
    return loaded


@examples(80)
@given(kind=KINDS, data=st.data())
def test_mutated_headers_load_or_are_refused(tmp_path: Path, seeds, kind: str,
                                             data: st.DataObject) -> None:
    seed, loader = seeds[kind]
    case = _case(tmp_path, seed)
    header = case / _header_name(case)
    doc = json.loads(header.read_text())
    edited = data.draw(mutated_json(doc), label="header")
    header.write_text(json.dumps(edited))
    _load(loader, case)


@examples(40)
@given(kind=KINDS, data=st.data())
def test_header_bytes_load_or_are_refused(tmp_path: Path, seeds, kind: str,
                                          data: st.DataObject) -> None:
    seed, loader = seeds[kind]
    case = _case(tmp_path, seed)
    header = case / _header_name(case)
    header.write_bytes(data.draw(mutated_bytes(header.read_bytes()), label="header"))
    _load(loader, case)


@examples(60)
@given(kind=KINDS, data=st.data())
def test_mutated_tensors_load_or_are_refused(tmp_path: Path, seeds, kind: str,
                                             data: st.DataObject) -> None:
    seed, loader = seeds[kind]
    case = _case(tmp_path, seed)
    weights = case / WEIGHTS_FILE
    raw = weights.read_bytes()
    head = 8 + int.from_bytes(raw[:8], "little")  # the length word and the JSON header
    weights.write_bytes(data.draw(mutated_bytes(raw, head=head), label="weights"))
    _load(loader, case)


@examples(30)
@given(kind=KINDS, data=st.data())
def test_rewritten_tensors_load_or_are_refused(tmp_path: Path, seeds, kind: str,
                                               data: st.DataObject) -> None:
    """Valid safetensors files with tensors renamed, reshaped, retyped or non-finite."""
    from safetensors.numpy import load_file, save_file

    seed, loader = seeds[kind]
    case = _case(tmp_path, seed)
    tensors = load_file(str(case / WEIGHTS_FILE))
    name = data.draw(st.sampled_from(sorted(tensors)), label="tensor")
    how = data.draw(st.sampled_from(["drop", "rename", "reshape", "dtype", "nan", "extra"]))
    array = tensors[name]
    if how == "drop":
        del tensors[name]
    elif how == "rename":
        tensors[name + "x"] = tensors.pop(name)
    elif how == "reshape":
        tensors[name] = np.resize(array, data.draw(st.lists(st.integers(0, 5), max_size=3)))
    elif how == "dtype":
        dtype = data.draw(st.sampled_from(["float16", "int64", "uint8", "bool", "complex64"]))
        if dtype == "complex64":  # safetensors has no complex type: the save refuses it
            dtype = "int8"
        tensors[name] = array.astype(dtype)
    elif how == "nan":
        flat = array.astype(np.float64).ravel()
        if flat.size:
            flat[data.draw(st.integers(0, flat.size - 1))] = data.draw(
                st.sampled_from([np.nan, np.inf, -np.inf, 1e300]))
        tensors[name] = flat.reshape(array.shape).astype(array.dtype)
    else:
        tensors["extra"] = np.zeros(2)
    save_file(tensors, str(case / WEIGHTS_FILE))
    _load(loader, case)


@examples(2)
@given(kind=st.sampled_from(["engine", "controller"]), data=st.data())
def test_intact_seed_loads(tmp_path: Path, seeds, kind: str, data: st.DataObject) -> None:
    """The oracle's other half: an unedited copy loads (so refusals above mean something)."""
    seed, loader = seeds[kind]
    assert _load(loader, _case(tmp_path, seed)) is not None


@pytest.mark.skipif(not HAVE_TORCH, reason="the deep model needs the .[deep] extra (torch)")
@pytest.mark.parametrize("key", ["hidden", "n_lag", "nx"])
def test_a_huge_deep_structure_is_refused_before_allocating(tmp_path: Path, seeds,
                                                           key: str) -> None:
    """What make fuzz found: ``hidden: 1e9`` built the network (16 GB) before any check,
    and the OOM killer ended the run; now the shapes are checked first."""
    seed, loader = seeds["deep"]
    case = _case(tmp_path, seed)
    doc = json.loads((case / "model.json").read_text())
    doc["structure"][key] = 10**9
    (case / "model.json").write_text(json.dumps(doc))
    assert _load(loader, case) is None
