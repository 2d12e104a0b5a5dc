"""CSV and bag columns as experiments: headers, quotes, ragged rows, bad values."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from diesel_ros.bag import write_signals
from diesel_ros.fitting.dataset import (
    DataError,
    load_experiment,
    load_experiments,
    read_csv_columns,
)


def write(tmp_path: Path, text: str, name: str = "data.csv") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_quoted_header_trailing_commas_and_ragged_extra_columns(tmp_path: Path) -> None:
    path = write(tmp_path, '"u in",  "y, out" ,"note",,\n'
                           "1, 10, first,,\n"
                           '2,20,"",\n'
                           "3,30\n"
                           "\n"
                           "4,40,x,y,z,extra\n")
    cols = read_csv_columns(path, ["u in", "y, out"])
    np.testing.assert_array_equal(cols["u in"], [1, 2, 3, 4])
    np.testing.assert_array_equal(cols["y, out"], [10, 20, 30, 40])


def test_no_header_names_columns_by_index(tmp_path: Path) -> None:
    path = write(tmp_path, "0.5,1e-3,7\n1.5,2E-3,8\n")
    cols = read_csv_columns(path, ["0", "2"])
    np.testing.assert_array_equal(cols["0"], [0.5, 1.5])
    np.testing.assert_array_equal(cols["2"], [7, 8])


def test_semicolon_tab_and_whitespace_delimiters(tmp_path: Path) -> None:
    for i, sep in enumerate((";", "\t", "   ")):
        path = write(tmp_path, f"# a comment\nu{sep}y\n1{sep}2\n3{sep}4\n", f"d{i}.csv")
        np.testing.assert_array_equal(read_csv_columns(path, ["y"])["y"], [2, 4])


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("u,y\n1,2\n3,abc\n", "data.csv: row 3, column 'y': 'abc' is not a number"),
        ("u,y\n1,2\n3\n", "data.csv: row 3, column 'y': missing value"),
        ("u,y\n1,2\n3,\n", "data.csv: row 3, column 'y': missing value"),
        ("u,y\n1,2\n3,nan\n", "data.csv: row 3, column 'y': 'nan' is not finite"),
        ("u,y\n1,inf\n", "data.csv: row 2, column 'y': 'inf' is not finite"),
        ("u,z\n1,2\n", "data.csv: no column 'y' (columns: 'u', 'z')"),
        ("1,2\n", "data.csv: no column 'u' (columns: none (no header row))"),
        ("u,y\n", "data.csv: no data rows after the header"),
        ("", "data.csv: no data rows"),
    ],
)
def test_bad_value_names_file_row_and_column(tmp_path: Path, text: str, message: str) -> None:
    path = write(tmp_path, text)
    with pytest.raises(DataError) as err:
        read_csv_columns(path, ["u", "y"])
    assert message in str(err.value)
    assert "\n" not in str(err.value)


def test_unused_bad_columns_are_ignored(tmp_path: Path) -> None:
    path = write(tmp_path, "u,junk,y\n1,abc,2\n3,,4\n")
    exp = load_experiment(path, ["u"], "y")
    np.testing.assert_array_equal(exp.u[:, 0], [1, 3])
    np.testing.assert_array_equal(exp.y, [2, 4])


def test_bag_topics_are_columns(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    n = 50
    write_signals(bag, {"pump_position": np.linspace(0.2, 0.8, n),
                        "speed": np.linspace(1000, 1500, n)}, sample_time=0.1)
    exp = load_experiment(bag, ["/engine/pump_position"], "/engine/speed")
    assert exp.n_samples == n and exp.sample_time == pytest.approx(0.1)
    np.testing.assert_allclose(exp.y, np.linspace(1000, 1500, n))
    with pytest.raises(DataError, match="has no topic /engine/nothing"):
        load_experiment(bag, ["/engine/nothing"], "/engine/speed")


def test_missing_source_and_several_experiments(tmp_path: Path) -> None:
    with pytest.raises(DataError, match="no such file or bag directory"):
        load_experiment(tmp_path / "absent.csv", ["u"], "y")
    a = write(tmp_path, "u,y\n1,2\n3,4\n", "a.csv")
    b = write(tmp_path, "y,u\n5,6\n7,8\n9,10\n", "b.csv")
    exps = load_experiments([a, b], ["u"], "y")
    assert [e.n_samples for e in exps] == [2, 3]
    np.testing.assert_array_equal(exps[1].u[:, 0], [6, 8, 10])


def test_byte_order_mark_and_windows_line_ends(tmp_path: Path) -> None:
    path = tmp_path / "excel.csv"
    path.write_bytes("\ufeffu;y\r\n1,5;2\r\n3;4\r\n".encode())
    with pytest.raises(DataError, match="row 2, column 'u': '1,5' is not a number"):
        read_csv_columns(path, ["u", "y"])
    path.write_bytes("\ufeffu;y\r\n1;2\r\n3;4\r\n".encode())
    np.testing.assert_array_equal(read_csv_columns(path, ["u"])["u"], [1, 3])
