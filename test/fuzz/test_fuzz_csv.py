"""The CSV reader of ``diesel-ros fit`` under generated files.

Each case ends in the columns asked for (equal lengths, every value finite) or one
:class:`DataError`; a table written from known numbers reads back exactly.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from fuzzing import case_limits, examples
from hypothesis import assume, given
from hypothesis import strategies as st

from diesel_ros.fitting.dataset import DataError, read_csv_columns

DELIMITERS = [",", ";", "\t", " "]
#: Cells that a hand-made or exported CSV may hold: numbers in every spelling, text,
#: quotes, the empty cell, non-finite numbers, and characters that trip parsers.
JUNK_CELLS = st.sampled_from(
    ["", " ", "nan", "NaN", "inf", "-inf", "1e999", "0x10", "1_000", "1,5", '"', '""', "'",
     '"1"', '"a,b"', "\x00", "\ufeff", "\u2028", "\x0c", "\r", "#", "²", "١٢", "--1", "1e",
     "None", "true", "\\", "é"])
NUMBERS = st.floats(allow_nan=True, allow_infinity=True, width=64).map(repr)
CELLS = st.one_of(NUMBERS, st.integers(-10**30, 10**30).map(str), JUNK_CELLS,
                  st.text(max_size=6))
NAMES = st.one_of(st.sampled_from(["u", "y", "0", "1", "2", "3", "10", " u", "²", "u "]),
                  st.text(max_size=4))


def _line(cells: list[str], delimiter: str) -> str:
    return delimiter.join(cells)


@st.composite
def csv_texts(draw: st.DrawFn) -> str:
    """A CSV-like text: maybe comments, a header, rows of mixed cells, odd line ends."""
    delimiter = draw(st.sampled_from(DELIMITERS))
    width = draw(st.integers(1, 4))
    lines = []
    if draw(st.booleans()):
        lines.append("# " + draw(st.text(max_size=8)))
    if draw(st.booleans()):
        lines.append(_line(draw(st.lists(NAMES, min_size=1, max_size=width + 1)), delimiter))
    for _ in range(draw(st.integers(0, 6))):
        row = draw(st.lists(CELLS, min_size=0, max_size=width + 1))
        lines.append(_line(row, delimiter))
    end = draw(st.sampled_from(["\n", "\r\n", "\r", "\n\n"]))
    return draw(st.sampled_from(["", "\ufeff"])) + end.join(lines)


def _check(path: Path, names: list[str]) -> None:
    """One case: the columns asked for, all finite and of one length, or a DataError."""
    with case_limits():
        try:
            columns = read_csv_columns(path, names)
        except DataError as exc:
            assert str(exc).startswith(str(path)), exc  # the message names the file
            return
    assert set(columns) == set(names)
    lengths = {len(v) for v in columns.values()}
    assert len(lengths) == 1 and lengths.pop() > 0
    for values in columns.values():
        assert values.dtype == float and np.all(np.isfinite(values))


@examples(120)
@given(text=csv_texts(), names=st.lists(NAMES, min_size=1, max_size=3, unique=True))
def test_generated_csv_text_reads_or_is_refused(tmp_path: Path, text: str,
                                                names: list[str]) -> None:
    path = tmp_path / "data.csv"
    path.write_text(text, encoding="utf-8", newline="")
    _check(path, names)


@examples(60)
@given(data=st.binary(max_size=300), names=st.lists(NAMES, min_size=1, max_size=2))
def test_arbitrary_bytes_read_or_are_refused(tmp_path: Path, data: bytes,
                                             names: list[str]) -> None:
    path = tmp_path / "data.csv"
    path.write_bytes(data)
    _check(path, list(dict.fromkeys(names)))


@examples(60)
@given(table=st.lists(st.lists(st.floats(allow_nan=False, allow_infinity=False, width=64),
                               min_size=3, max_size=3), min_size=1, max_size=8),
       delimiter=st.sampled_from(DELIMITERS), header=st.booleans())
def test_a_table_of_numbers_reads_back_exactly(tmp_path: Path, table: list[list[float]],
                                               delimiter: str, header: bool) -> None:
    path = tmp_path / "data.csv"
    lines = ([delimiter.join(["t", "u", "y"])] if header else []) + [
        delimiter.join(repr(v) for v in row) for row in table]
    path.write_text("\n".join(lines) + "\n")
    names = ["u", "y"] if header else ["1", "2"]
    with case_limits():
        columns = read_csv_columns(path, names)
    expected = np.array(table)
    for j, name in enumerate(names, start=1):
        assert columns[name].tolist() == expected[:, j].tolist()
    assert all(math.isfinite(v) for v in columns[names[0]])


@examples(5)
@given(text=csv_texts())
def test_fit_on_a_refused_csv_prints_one_error_line(tmp_path: Path, capsys, text: str) -> None:
    """``diesel-ros fit`` on a file the reader refuses: one ``error:`` line, exit 2, no model."""
    from diesel_ros.cli import main

    path = tmp_path / "data.csv"
    path.write_text(text, encoding="utf-8", newline="")
    try:
        read_csv_columns(path, ["u", "y"])
    except DataError:
        pass
    else:
        assume(False)  # a file the reader takes would start a fit: not this test's business
    out = tmp_path / "model"
    capsys.readouterr()
    with case_limits(60):
        code = main(["fit", str(path), "--inputs", "u", "--output", "y", "--out", str(out)])
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.startswith("error: ")]
    assert code == 2 and len(lines) == 1 and "Traceback" not in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["data.csv"]
