"""Fit, simulate, save and load a single MISO model of any system (``diesel-ros fit``).

:func:`fit_model` takes experiments (:mod:`.dataset`) and returns a :class:`FittedModel`:
an NNOE chosen by held-out free-run error (:mod:`diesel_ros.nnsysid.heldout`), a deep
SUBNET model (:mod:`.deep`), or with ``kind="auto"`` whichever of the two free-runs better
on the same held-out data. Both are judged on the split
:func:`diesel_ros.nnsysid.segments.make_folds` makes (the deep model on its last fold),
so the comparison is on data neither was trained on.

A model directory is ``model.json`` (kind, columns, structure, scaling, the selection
report) and ``weights.safetensors``, format ``diesel_ros.generic_model``; loading runs
no code from it. :func:`save_model_dir` writes it through
:func:`diesel_ros.outputs.atomic_directory` (a staging directory beside the target,
renamed at the end), so a failed or interrupted fit leaves nothing behind.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from .. import __version__
from ..fileformat import FileFormat, read_header, read_tensors, write_directory
from ..nnsysid.errors import IdentificationError, ModelFileError
from ..nnsysid.heldout import SearchSpace, search_folds, select_nnoe
from ..nnsysid.metrics import fit_percent
from ..nnsysid.nnoe import NNOE
from ..nnsysid.segments import Segment
from ..outputs import atomic_directory
from ..progress import Report
from .dataset import Experiment

KINDS = ("auto", "nnoe", "deep")
GENERIC_FORMAT = FileFormat(
    name="diesel_ros.generic_model", version=1, header_file="model.json", error=ModelFileError
)


@dataclass
class FittedModel:
    """One trained MISO model, its columns and how it was chosen."""

    kind: str
    inputs: list[str]
    output: str
    net: Any  # NNOE or deep.DeepModel
    heldout_rmse: float
    report: dict[str, Any] = field(default_factory=dict)
    sample_time: float | None = None

    @property
    def max_lag(self) -> int:
        """Measured outputs a free run starts from."""
        return int(self.net.max_lag)

    def simulate(self, u: np.ndarray, y: np.ndarray | None = None) -> np.ndarray:
        """Free run over ``u``: from the first ``max_lag`` outputs of ``y`` when given.

        Without ``y``, the NNOE starts from its training mean output (held over the
        first ``max_lag`` samples) and the deep model from rest (see its docstring).
        """
        u = np.asarray(u, dtype=float)
        if u.ndim != 2 or u.shape[1] != len(self.inputs):
            raise IdentificationError(
                f"the model has {len(self.inputs)} input(s) ({', '.join(self.inputs)}), "
                f"the data {u.shape[1] if u.ndim == 2 else '?'}"
            )
        if u.shape[0] <= self.max_lag:
            raise IdentificationError(
                f"{u.shape[0]} samples: the model needs more than {self.max_lag} to simulate"
            )
        if self.kind == "deep":
            return np.asarray(self.net.simulate(u, y))
        y0 = (np.full(self.max_lag, float(self.net.scaling_["y_mean"])) if y is None
              else np.asarray(y, dtype=float)[: self.max_lag])
        return np.asarray(self.net.simulate(u, y0))


def check_experiments(experiments: Sequence[Experiment]) -> list[Segment]:
    """The records as (u, y) pairs, refused when an input or the output never moves."""
    segments = []
    for e in experiments:
        if e.y is None:
            raise IdentificationError(f"{e.source}: the output column is needed to fit")
        segments.append((e.u, e.y))
    u = np.vstack([s[0] for s in segments])
    y = np.concatenate([s[1] for s in segments])
    for i in np.flatnonzero(np.ptp(u, axis=0) == 0):
        raise IdentificationError(f"input {int(i) + 1} is constant over all the data: "
                                  f"nothing can be learnt about its effect")
    if np.ptp(y) == 0:
        raise IdentificationError("the output is constant over all the data")
    return segments


def metrics(y: np.ndarray, yhat: np.ndarray, skip: int) -> dict[str, float]:
    """RMSE, FIT (%, as ``identify`` reports it) and sample count after ``skip``."""
    y, yhat = np.asarray(y, dtype=float)[skip:], np.asarray(yhat, dtype=float)[skip:]
    return {"rmse": float(np.sqrt(np.mean((y - yhat) ** 2))),
            "fit": float(fit_percent(y, yhat)), "n": int(y.size)}


def fit_model(
    experiments: Sequence[Experiment],
    inputs: Sequence[str],
    output: str,
    kind: str = "auto",
    space: SearchSpace | None = None,
    deep_settings: Any = None,
    progress: Report | None = None,
) -> FittedModel:
    """Fit a model of ``output`` from ``inputs`` over the experiments (module doc).

    Raises:
        IdentificationError: unknown kind, records too short, constant signals.
    """
    if kind not in KINDS:
        raise IdentificationError(f"kind must be one of {', '.join(KINDS)}, got {kind!r}")
    segments = check_experiments(experiments)
    space = space or SearchSpace()
    space.check()
    started = time.perf_counter()
    ts = experiments[0].sample_time
    candidates: list[_Fitted] = []
    skipped: list[str] = []
    if kind in ("nnoe", "auto"):
        nnoe_space = space
        if kind == "auto" and space.budget is not None:
            nnoe_space = replace(space, budget=space.budget * NNOE_SHARE)
        candidates.append(_fit_nnoe(segments, nnoe_space, progress, kind == "auto"))
    if kind in ("deep", "auto"):
        left = None if space.budget is None else space.budget - (time.perf_counter() - started)
        if kind == "auto" and left is not None and left < MIN_DEEP_SECONDS:
            skipped.append(f"deep: {max(left, 0.0):.0f} s of the budget left, it needs at "
                           f"least {MIN_DEEP_SECONDS:g} s")
            if progress:
                progress(f"auto: {skipped[-1]}; keeping the NNOE")
        else:
            candidates.append(_fit_deep(segments, space, deep_settings, progress, left))
    best = min(candidates, key=lambda c: c.compared_rmse)
    report = dict(best.report)
    if kind == "auto":
        report["auto"] = {c.kind: {"heldout_rmse": c.compared_rmse,
                                   "seconds": c.report.get("seconds")} for c in candidates}
        report["auto_skipped"] = skipped
    return FittedModel(best.kind, list(inputs), output, best.net, best.heldout_rmse, report, ts)


#: With ``kind="auto"`` and a budget, the NNOE search may use this share of it; the deep
#: model gets the rest and whatever the NNOE search left unused.
NNOE_SHARE = 0.5
#: Below this many seconds the deep model learns too little to be worth its import.
MIN_DEEP_SECONDS = 30.0


@dataclass
class _Fitted:
    """One kind's model; ``compared_rmse`` is its held-out RMSE on the split both see."""

    kind: str
    net: Any
    heldout_rmse: float
    compared_rmse: float
    report: dict[str, Any]


def _fit_nnoe(
    segments: list[Segment], space: SearchSpace, progress: Report | None, compare: bool
) -> _Fitted:
    """The NNOE chosen by held-out error; with ``compare``, its score on the last fold.

    The last fold is the split the deep model is trained and early-stopped on; the search
    scored the chosen candidate on it already (``fold_rmse``), so no extra fit is needed.
    """
    selection = select_nnoe(segments, space, progress)
    report = selection.to_dict()
    compared = selection.heldout_rmse
    if compare and len(selection.fold_rmse) > 1:
        compared = report["last_fold_rmse"] = selection.fold_rmse[-1]
    return _Fitted("nnoe", selection.model, selection.heldout_rmse, compared, report)


def _skip(space: SearchSpace, segments: list[Segment]) -> int:
    from ..nnsysid.heldout import max_candidate_lag

    return max_candidate_lag(space, segments[0][0].shape[1])


def _fit_deep(
    segments: list[Segment], space: SearchSpace, settings: Any, progress: Report | None,
    left: float | None = None,
) -> _Fitted:
    """The deep model, trained on the last fold and early-stopped on its held-out part.

    ``left`` (seconds of the budget left, None: no budget) caps its training time; 5 %
    of it is kept for the import, the last held-out run and writing the model.
    """
    from .deep import DeepSettings, fit_deep

    settings = settings or space.shared(DeepSettings)
    if left is not None:
        settings = replace(settings, max_seconds=max(min(settings.max_seconds, 0.95 * left), 1.0))
    fold = search_folds(segments, space)[-1]
    skip = max(_skip(space, segments), settings.n_lag)
    model, report = fit_deep(fold.train, fold.held, settings, skip, progress)
    return _Fitted("deep", model, report["heldout_rmse"], report["heldout_rmse"], report)


# ----------------------------------------------------------------------- files
def _header(model: FittedModel) -> dict[str, Any]:
    net = model.net
    if model.kind == "nnoe":
        structure: dict[str, Any] = net.structure()
        mask = getattr(net, "mask_", None)
        if mask is not None:  # an OBS-pruned network: its removed weights stay removed
            structure["pruned"] = np.flatnonzero(~np.asarray(mask, dtype=bool)).tolist()
        scaling = net.scaling_
    else:
        structure = {"n_u": net.n_u, **net.settings.structure()}
        scaling = net.scaling
    return {"kind": model.kind, "inputs": model.inputs, "output": model.output,
            "sample_time": model.sample_time, "structure": structure,
            "scaling": {k: np.asarray(v).tolist() for k, v in scaling.items()},
            "heldout_rmse": model.heldout_rmse, "report": model.report,
            "diesel_ros_version": __version__, "written": time.strftime("%Y-%m-%dT%H:%M:%S")}


def save_model_dir(model: FittedModel, directory: Path | str) -> Path:
    """Write the model; the directory appears complete or not at all (module doc).

    Raises:
        IdentificationError: ``directory`` exists and is not a model directory (a file,
            or a directory that holds other things): it is never replaced.
    """
    tensors = ({"theta": model.net.theta_} if model.kind == "nnoe" else model.net.tensors())
    with atomic_directory(directory, replaceable=_check_replaceable) as staging:
        write_directory(GENERIC_FORMAT, staging, _header(model), tensors)
    return Path(directory)


def _check_replaceable(target: Path) -> None:
    """Only a model directory (or an empty one) is replaced by a new model."""
    foreign = not target.is_dir() or (
        any(target.iterdir()) and not (target / "model.json").exists()
    )
    if foreign:
        raise IdentificationError(f"{target} exists and is not a model directory: not replaced")


def _need(doc: dict[str, Any], key: str, kind: type | tuple[type, ...], where: str) -> Any:
    value = doc.get(key)
    if not isinstance(value, kind) or isinstance(value, bool):
        raise ModelFileError(f"{where}: {key!r} is missing or of the wrong type")
    return value


def _scaling(doc: dict[str, Any], n_u: int, where: str) -> dict[str, np.ndarray]:
    sc = _need(doc, "scaling", dict, where)
    try:
        out = {k: np.asarray(sc[k], dtype=float) for k in ("u_mean", "u_std", "y_mean", "y_std")}
    except (KeyError, TypeError, ValueError):
        raise ModelFileError(f"{where}: 'scaling' lacks a field or holds a non-number") from None
    if out["y_mean"].size != 1 or out["y_std"].size != 1:  # [] or [1, 2]: not one number
        raise ModelFileError(f"{where}: 'scaling' y_mean and y_std must be one number each")
    out["y_mean"], out["y_std"] = out["y_mean"].reshape(()), out["y_std"].reshape(())
    if out["u_mean"].shape != (n_u,) or out["u_std"].shape != (n_u,) or not all(
        np.all(np.isfinite(v)) for v in out.values()) or np.any(out["u_std"] <= 0) or not (
            float(out["y_std"]) > 0):
        raise ModelFileError(f"{where}: 'scaling' does not match {n_u} input(s)")
    return out


def load_model_dir(directory: Path | str) -> FittedModel:
    """Read a model written by :func:`save_model_dir`, checking everything it needs.

    Raises:
        ModelFileError: missing, foreign (another format, e.g. an engine model), of
            another version, or inconsistent.
    """
    doc = read_header(GENERIC_FORMAT, directory)
    where = str(Path(directory) / GENERIC_FORMAT.header_file)
    kind = doc.get("kind")
    if kind not in ("nnoe", "deep"):
        raise ModelFileError(
            f"{where}: unknown model kind {kind!r} (this version reads nnoe, deep)"
        )
    inputs = [str(s) for s in _need(doc, "inputs", list, where)]
    output = str(_need(doc, "output", str, where))
    st = _need(doc, "structure", dict, where)
    scaling = _scaling(doc, len(inputs), where)
    try:
        net = _nnoe_net(st, scaling, directory) if kind == "nnoe" else _deep_net(
            st, scaling, len(inputs), directory, where)
    except (TypeError, ValueError, KeyError) as exc:
        raise ModelFileError(f"{where}: bad structure ({exc})") from None
    rmse = doc.get("heldout_rmse")
    ts = doc.get("sample_time")
    return FittedModel(str(kind), inputs, output, net,
                       float(rmse) if isinstance(rmse, (int, float)) else math.nan,
                       doc.get("report") or {}, float(ts) if isinstance(ts, (int, float)) else None)


def _nnoe_net(st: dict[str, Any], scaling: dict[str, np.ndarray], directory: Path | str) -> NNOE:
    net = NNOE(st["na"], st["nb"], st["nk"], st["hidden"], weight_decay=st.get("weight_decay", 0.0))
    if len(net.nb) != scaling["u_mean"].size:
        raise ValueError("nb does not match the inputs")
    theta = read_tensors(GENERIC_FORMAT, directory, {"theta": (net.n_params,)})["theta"]
    pruned, mask = st.get("pruned"), None
    if pruned is not None:
        index = np.asarray(pruned, dtype=int)
        if index.ndim != 1 or np.any((index < 0) | (index >= net.n_params)) or np.any(
                theta[index] != 0):
            raise ValueError("'pruned' names weights that do not exist or are not zero")
        mask = np.ones(net.n_params, dtype=bool)
        mask[index] = False
    net.set_weights(theta, scaling, mask)
    return net


def _deep_net(st: dict[str, Any], scaling: dict[str, np.ndarray], n_u: int,
              directory: Path | str, where: str) -> Any:
    from .deep import DeepModel, DeepSettings

    if int(st["n_u"]) != n_u or min(int(st[k]) for k in ("n_lag", "nx", "hidden")) < 1:
        raise ValueError("n_u, n_lag, nx, hidden must be positive and match the inputs")
    settings = replace(DeepSettings(), n_lag=int(st["n_lag"]), nx=int(st["nx"]),
                       hidden=int(st["hidden"]))
    # shapes first, the network after: a damaged structure must not allocate gigabytes
    tensors = read_tensors(GENERIC_FORMAT, directory, DeepModel.structure_shapes(n_u, settings))
    model = DeepModel(n_u, settings, scaling, "cpu")
    model.load_tensors(tensors)
    return model
