"""The NNSYSID-in-Octave side of the NNOE benchmark: skips with a reason, parses a result.

Octave and the toolbox are not project dependencies, so these tests never run the real
``nnoe``: a stand-in ``octave`` on PATH checks what the benchmark hands it (the script,
the data files) and answers as the real one does.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

import numpy as np
import pytest

from diesel_ros.benchmarks import nnoe as bench

U, Y = bench.narendra_data(50, 0)


def _fake_octave(bin_dir: Path, body: str) -> None:
    exe = bin_dir / "octave"
    exe.write_text("#!/bin/sh\n" + body)
    exe.chmod(exe.stat().st_mode | stat.S_IXUSR)


def test_skipped_without_octave(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv("PATH", str(tmp_path))  # an empty directory: no octave
    monkeypatch.setenv(bench.NNSYSID_ENV, str(tmp_path))
    assert bench.octave_nnoe(U, Y) == {"skipped": "octave is not on PATH"}


def test_skipped_without_toolbox(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    _fake_octave(tmp_path, "exit 0\n")
    monkeypatch.setenv("PATH", str(tmp_path))
    monkeypatch.delenv(bench.NNSYSID_ENV, raising=False)
    assert "NNSYSID_DIR is not set" in bench.octave_nnoe(U, Y)["skipped"]
    monkeypatch.setenv(bench.NNSYSID_ENV, str(tmp_path))  # a directory without nnoe.m
    assert "no nnoe.m" in bench.octave_nnoe(U, Y)["skipped"]


def test_result_parsed_and_data_handed_over(monkeypatch: pytest.MonkeyPatch,
                                            tmp_path: Path) -> None:
    toolbox = tmp_path / "toolbox"
    toolbox.mkdir()
    (toolbox / "nnoe.m").write_text("% stand-in\n")
    seen = tmp_path / "seen"
    # the stand-in keeps the script and the data, then prints nnoe's progress and a result
    _fake_octave(tmp_path, f"""for last; do :; done
cp "$last" {seen}.m; cp u.txt {seen}_u.txt; cp y.txt {seen}_y.txt
printf 'Network training started\\niteration # 1\\r\\nNNOE_RESULT 12.5 11.25 97 0.00071\\n'
""")
    monkeypatch.setenv("PATH", f"{tmp_path}{os.pathsep}{os.environ['PATH']}")
    monkeypatch.setenv(bench.NNSYSID_ENV, str(toolbox))
    out = bench.octave_nnoe(U, Y, hidden=3, max_iter=7)
    assert out["seconds"] == 12.5 and out["cpu_seconds"] == 11.25
    assert out["accepted_iterations"] == 97
    assert out["mse"] == pytest.approx(2 * 0.00071)  # NNSYSID's criterion is SSE / (2 N)
    script = Path(f"{seen}.m").read_text()
    assert f"addpath('{toolbox.resolve()}')" in script
    assert "NetDef = ['HHH'; 'L--']" in script and "tr.maxiter = 7;" in script
    assert "nnoe(NetDef, [2 2 1]" in script
    np.testing.assert_allclose(np.loadtxt(f"{seen}_u.txt"), U[:, 0])
    np.testing.assert_allclose(np.loadtxt(f"{seen}_y.txt"), Y)


def test_octave_without_result_says_why(monkeypatch: pytest.MonkeyPatch,
                                        tmp_path: Path) -> None:
    (tmp_path / "nnoe.m").write_text("% stand-in\n")
    _fake_octave(tmp_path, "echo \"error: 'pmntanh' undefined\" >&2; exit 1\n")
    monkeypatch.setenv("PATH", f"{tmp_path}{os.pathsep}{os.environ['PATH']}")
    monkeypatch.setenv(bench.NNSYSID_ENV, str(tmp_path))
    why = bench.octave_nnoe(U, Y)["skipped"]
    assert "exited 1" in why and "pmntanh" in why
