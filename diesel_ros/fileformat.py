"""The one on-disk format of diesel_ros: a JSON header beside a safetensors weights file.

Identified models (:mod:`diesel_ros.identification.storage`) and trained controllers
(:mod:`diesel_ros.control.persistence`) are both a directory holding a small JSON
document (structure, scaling, configuration) and ``weights.safetensors`` (named arrays).
Both halves are data only: JSON is parsed, safetensors holds raw arrays behind a JSON
header, so loading a file never executes code from it (unlike pickle or ``torch.load``).

Every header carries ``format`` (what the directory holds, e.g. ``"diesel_ros.model"``)
and ``format_version`` (the layout of that thing), so a foreign or future file is refused
with a message that says so instead of failing later on a missing key. Every check a
corrupt or foreign file can fail is made here, with the error class of the
:class:`FileFormat` (a :class:`FileFormatError`) and a message naming the file.

:func:`json_safe` is the single place that turns Python and numpy values into strict
JSON (no NaN or Infinity: they become null); the reports of the CLI use it too.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

WEIGHTS_FILE = "weights.safetensors"
#: The key of the layout version in every header written from now on.
VERSION_KEY = "format_version"


class FileFormatError(Exception):
    """A saved directory is missing, incomplete, corrupt, foreign or of another version.

    The areas derive their own classes from it (``ModelFileError``,
    ``ControllerFileError``), so a caller can catch one area's errors or every file error.
    """


def json_safe(value: Any) -> Any:
    """``value`` as plain JSON data: what ``json.dumps(..., allow_nan=False)`` accepts.

    Mappings become dicts with string keys, tuples and arrays lists, numpy scalars Python
    numbers. JSON has no NaN or infinity, so a non-finite float becomes None (null): an
    FPE that is not finite (more parameters than data), an unbounded guard (``inf``).
    Readers map null back where it has a meaning.

    Args:
        value: any nesting of mappings, sequences, numpy arrays and scalars.

    Returns:
        The same data built from dict, list, str, int, float, bool and None only.
    """
    if isinstance(value, Mapping):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_safe(value.tolist())
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value


@dataclass(frozen=True)
class FileFormat:
    """What one kind of saved directory looks like, and which errors its checks raise.

    Attributes:
        name: the ``format`` tag of the header, e.g. ``"diesel_ros.model"``.
        version: the ``format_version`` this code writes and reads.
        header_file: name of the JSON header in the directory.
        error: raised for every problem (a subclass of :class:`FileFormatError`).
        missing_error: raised instead of ``error`` when the directory or a file is
            absent (default: ``error``).
        legacy: ``(format name, version key)`` pairs of older writers whose layout is
            this one's at the same version number, read as if written now.
        weights_file: name of the safetensors file in the directory.
    """

    name: str
    version: int
    header_file: str
    error: type[FileFormatError] = FileFormatError
    missing_error: type[FileFormatError] | None = None
    legacy: tuple[tuple[str, str], ...] = field(default=())
    weights_file: str = WEIGHTS_FILE

    def missing(self, message: str) -> FileFormatError:
        """The error for an absent directory or file."""
        return (self.missing_error or self.error)(message)

    def corrupt(self, message: str) -> FileFormatError:
        """The error for a file that exists but is not what this format needs."""
        return self.error(message)


def write_directory(
    fmt: FileFormat,
    directory: Path | str,
    header: Mapping[str, Any],
    tensors: Mapping[str, np.ndarray],
) -> Path:
    """Write ``header`` (with ``format`` and ``format_version`` first) and ``tensors``.

    Args:
        fmt: the format to write.
        directory: created if needed; files already there are replaced.
        header: the JSON part; passed through :func:`json_safe`.
        tensors: the named arrays of the safetensors part (copied C-contiguous).

    Returns:
        The directory.
    """
    from safetensors.numpy import save_file

    path = Path(directory)
    path.mkdir(parents=True, exist_ok=True)
    doc = {"format": fmt.name, VERSION_KEY: fmt.version, **json_safe(dict(header))}
    arrays = {k: np.ascontiguousarray(v) for k, v in tensors.items()}
    save_file(arrays, str(path / fmt.weights_file), metadata={"format": fmt.name})
    (path / fmt.header_file).write_text(json.dumps(doc, indent=2, allow_nan=False) + "\n")
    return path


def read_header(fmt: FileFormat, directory: Path | str) -> dict[str, Any]:
    """Parse and check the JSON header of a directory written in ``fmt``.

    Args:
        fmt: the format expected.
        directory: the saved directory.

    Returns:
        The header as a dict (its ``format`` and ``format_version`` checked).

    Raises:
        FileFormatError: the ``fmt`` error class; the directory or header is missing,
            not JSON, not an object, of another format, or of another version.
    """
    path = Path(directory)
    header = path / fmt.header_file
    if not path.is_dir():
        raise fmt.missing(f"{path}: directory not found (expected a {fmt.name} directory)")
    if not header.is_file():
        raise fmt.missing(f"{header}: missing (is {path} a {fmt.name} directory?)")
    try:
        doc = json.loads(header.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise fmt.corrupt(f"{header}: not valid JSON ({exc})") from None
    if not isinstance(doc, dict):
        raise fmt.corrupt(f"{header}: expected a JSON object at the top level")
    _check_identity(fmt, doc, str(header))
    return doc


def _check_identity(fmt: FileFormat, doc: Mapping[str, Any], where: str) -> None:
    """Refuse a header of another format, or of this format at another version."""
    name = doc.get("format")
    keys = {fmt.name: VERSION_KEY, **dict(fmt.legacy)}
    if not isinstance(name, str) or name not in keys:  # a list or object is no format name
        raise fmt.corrupt(f"{where}: not a {fmt.name} file (format {name!r})")
    version = doc.get(keys[name])
    if version != fmt.version or isinstance(version, bool):
        raise fmt.corrupt(
            f"{where}: {fmt.name} format version {version!r}, this diesel_ros reads version "
            f"{fmt.version}; write the file again with this version"
        )


def read_tensors(
    fmt: FileFormat, directory: Path | str, shapes: Mapping[str, tuple[int, ...]]
) -> dict[str, np.ndarray]:
    """Load the safetensors part and check it holds exactly ``shapes``, all finite.

    Args:
        fmt: the format expected.
        directory: the saved directory.
        shapes: every tensor the header's structure needs, by name, with its shape.

    Returns:
        Each tensor as a float64 array.

    Raises:
        FileFormatError: the ``fmt`` error class; the file is missing or not
            safetensors, a tensor is missing or extra, has the wrong shape, or holds
            NaN or infinite values.
    """
    from safetensors import SafetensorError
    from safetensors.numpy import load_file

    path = Path(directory) / fmt.weights_file
    if not path.is_file():
        raise fmt.missing(f"{path}: missing weights file")
    try:
        tensors = load_file(str(path))
    except (SafetensorError, OSError, ValueError) as exc:
        raise fmt.corrupt(f"{path}: not a valid safetensors file ({exc})") from None
    problems = [
        f"{what} tensor(s) {', '.join(repr(n) for n in sorted(names))}"
        for what, names in (("missing", set(shapes) - set(tensors)),
                            ("unexpected", set(tensors) - set(shapes)))
        if names
    ]
    if problems:
        raise fmt.corrupt(f"{path}: {'; '.join(problems)}")
    return {name: _checked(fmt, path, name, tensors[name], shape) for name, shape in
            shapes.items()}


def _checked(
    fmt: FileFormat, path: Path, name: str, tensor: np.ndarray, shape: tuple[int, ...]
) -> np.ndarray:
    """One tensor as float64, refused when its shape is not ``shape`` or it is not finite."""
    arr = np.asarray(tensor, dtype=float)
    if arr.shape != tuple(shape):
        raise fmt.corrupt(
            f"{path}: tensor {name!r} has shape {arr.shape}, the structure in "
            f"{fmt.header_file} needs {tuple(shape)}"
        )
    if not np.all(np.isfinite(arr)):
        raise fmt.corrupt(f"{path}: tensor {name!r} holds NaN or infinite values")
    return arr
