"""Columns of CSV files and bag directories as experiments for a generic MISO fit.

A data source is a CSV file or a bag directory; several sources are several experiments,
which a model never connects (no regressor reaches from one into the next).

CSV: the first non-blank, non-comment row is a header when any of its cells is not a
number; columns are then named by it (quotes removed, surrounding spaces stripped).
Without a header, columns are named by their 0-based index ("0", "1", ...); a number
also addresses a column of a file with a header when no header cell has that name.
Only the columns asked for are parsed, so extra columns may be ragged, empty or text.
The delimiter is the first of ``,``, ``;``, tab found in the first row, else whitespace.
Bags: the topics are the column names (``/engine/speed``), each a Float64 topic on the
bag's sample grid.

Every problem is an :class:`IdentificationError` whose message names the file, and for
CSV the row (1-based, as an editor shows it) and column.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..nnsysid.errors import IdentificationError


class DataError(IdentificationError):
    """A data file is unreadable, lacks a column, or holds a bad value in a used column."""


@dataclass(frozen=True)
class Experiment:
    """One record: inputs ``u`` (N x n_u) and, when asked for, the output ``y`` (N,)."""

    source: str
    u: np.ndarray
    y: np.ndarray | None
    sample_time: float | None = None

    @property
    def n_samples(self) -> int:
        """Number of samples of the record."""
        return int(self.u.shape[0])


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _rows(path: Path) -> Iterator[tuple[int, list[str]]]:
    """``(1-based line number, cells)`` of every non-blank, non-comment row."""
    try:
        text = path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as exc:
        raise DataError(f"{path}: not a text (UTF-8) CSV file ({exc.reason})") from None
    lines = text.splitlines()
    first = next((ln for ln in lines if ln.strip() and not ln.lstrip().startswith("#")), "")
    delimiter = next((d for d in (",", ";", "\t") if d in first), None)
    for number, line in enumerate(lines, start=1):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        if delimiter is None:
            yield number, line.split()
        else:
            yield number, next(csv.reader([line], delimiter=delimiter, skipinitialspace=True))


def _column_index(path: Path, header: list[str] | None, name: str) -> int:
    """The index of column ``name``: a header name, else a 0-based number."""
    if header is not None and name in header:
        return header.index(name)
    if name.isascii() and name.isdigit():  # str.isdigit() also takes "²", which int() refuses
        return int(name)
    known = ", ".join(repr(h) for h in (header or []) if h) or "none (no header row)"
    raise DataError(f"{path}: no column {name!r} (columns: {known})")


def read_csv_columns(path: Path | str, names: Sequence[str]) -> dict[str, np.ndarray]:
    """The named columns of a CSV file as float arrays (see the module docstring).

    Raises:
        DataError: missing file or column, or a missing, non-numeric or non-finite
            value in a requested column (naming file, row and column).
    """
    path = Path(path)
    if not path.is_file():
        raise DataError(f"{path}: file not found")
    rows = _rows(path)
    first = next(rows, None)
    if first is None:
        raise DataError(f"{path}: no data rows")
    header = None if all(_is_number(c) for c in first[1] if c.strip()) else [
        c.strip() for c in first[1]
    ]
    index = {n: _column_index(path, header, n) for n in names}
    values: dict[str, list[float]] = {n: [] for n in names}
    data_rows = rows if header is not None else _chain(first, rows)
    for number, cells in data_rows:
        for name, i in index.items():
            values[name].append(_cell(path, number, name, cells, i))
    if not names or not values[names[0]]:
        raise DataError(f"{path}: no data rows after the header")
    return {n: np.asarray(v, dtype=float) for n, v in values.items()}


def _chain(
    first: tuple[int, list[str]], rest: Iterator[tuple[int, list[str]]]
) -> Iterator[tuple[int, list[str]]]:
    yield first
    yield from rest


def _cell(path: Path, row: int, name: str, cells: list[str], i: int) -> float:
    """The value of column ``i`` in one row, or an error naming file, row and column."""
    text = cells[i].strip() if i < len(cells) else ""
    if not text:
        raise DataError(f"{path}: row {row}, column {name!r}: missing value")
    try:
        value = float(text)
    except ValueError:
        raise DataError(f"{path}: row {row}, column {name!r}: {text!r} is not a number") from None
    if not math.isfinite(value):
        raise DataError(f"{path}: row {row}, column {name!r}: {text!r} is not finite")
    return value


def read_bag_columns(
    path: Path | str, topics: Sequence[str]
) -> tuple[dict[str, np.ndarray], float]:
    """The named topics of a bag on its sample grid, and the sample time in seconds."""
    from ..bag import BagError, read_signals
    from ..bag.signals import signal_name

    try:
        data = read_signals(Path(path), topics=list(topics))
    except BagError as exc:
        raise DataError(str(exc)) from None
    missing = [t for t in topics if signal_name(t) not in data.signals]
    if missing:
        raise DataError(f"bag {path}: no topic {missing[0]!r}")
    columns = {t: np.asarray(data.signals[signal_name(t)], dtype=float) for t in topics}
    for topic, col in columns.items():
        if not np.all(np.isfinite(col)):
            k = int(np.flatnonzero(~np.isfinite(col))[0])
            raise DataError(f"bag {path}, topic {topic}: sample {k} is NaN or infinite")
    return columns, data.sample_time


def load_experiment(
    path: Path | str, inputs: Sequence[str], output: str | None
) -> Experiment:
    """One data source (CSV file or bag directory) as an :class:`Experiment`."""
    path = Path(path)
    names = list(dict.fromkeys([*inputs, *([output] if output else [])]))
    sample_time = None
    if path.is_dir():
        columns, sample_time = read_bag_columns(path, names)
    elif path.exists():
        columns = read_csv_columns(path, names)
    else:
        raise DataError(f"{path}: no such file or bag directory")
    u = np.column_stack([columns[n] for n in inputs])
    y = columns[output] if output else None
    return Experiment(str(path), u, y, sample_time)


def load_experiments(
    paths: Sequence[Path | str], inputs: Sequence[str], output: str | None
) -> list[Experiment]:
    """Every source as an experiment; all must share the columns and the sample time."""
    if not paths:
        raise DataError("no data given")
    if not inputs:
        raise DataError("no input columns given")
    experiments = [load_experiment(p, inputs, output) for p in paths]
    times = {e.sample_time for e in experiments if e.sample_time is not None}
    if len(times) > 1:
        raise DataError(f"the bags have different sample times: {sorted(times)} s")
    return experiments
