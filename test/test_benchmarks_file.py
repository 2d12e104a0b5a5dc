"""docs/BENCHMARKS.md comes from a run of the committed code (issue 19).

``make bench`` writes the commit it measured into the file's header. The figures are
current when that commit holds the last change to every benchmarked module
(``diesel_ros.benchmarks.BENCHMARKED_PATHS``) and the tree was clean; a later change to
one of them means the file describes other code, and this test says which files moved
and that ``make bench`` must be rerun. Every figure the docs quote has its section, and
none of them failed.
"""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

from diesel_ros.benchmarks import BENCHMARKED_PATHS, SECTIONS

ROOT = Path(__file__).resolve().parent.parent
BENCHMARKS = ROOT / "docs" / "BENCHMARKS.md"
HEADER = re.compile(r"<!-- written by `make bench` on (\d{4}-\d\d-\d\d \d\d:\d\d) .*?"
                    r"from commit (\S+) at load average")


def _git(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(["git", "-C", str(ROOT), *args], capture_output=True, text=True,
                          timeout=60)


def _measured() -> str:
    text = BENCHMARKS.read_text()
    assert "<!-- measured -->" in text, "docs/BENCHMARKS.md has no measured block"
    return text.split("<!-- measured -->", 1)[1]


def test_the_header_names_a_clean_commit() -> None:
    found = HEADER.search(_measured())
    assert found, "the measured block has no `make bench` header naming a commit: rerun it"
    commit = found.group(2)
    assert commit != "unknown", "make bench ran outside a git checkout"
    assert not commit.endswith("-dirty"), (
        f"make bench measured uncommitted changes ({commit}): commit, then rerun it")


def test_no_benchmarked_module_changed_after_the_measured_commit() -> None:
    if _git("rev-parse", "--git-dir").returncode != 0:
        pytest.skip("not a git checkout: no history to compare the header with")
    found = HEADER.search(_measured())
    assert found
    commit = found.group(2)
    if _git("cat-file", "-e", f"{commit}^{{commit}}").returncode != 0:
        pytest.skip(f"commit {commit} of the header is not in this clone (shallow?)")
    changed = _git("diff", "--name-only", commit, "HEAD", "--", *BENCHMARKED_PATHS)
    assert changed.returncode == 0, changed.stderr
    moved = changed.stdout.split()
    assert not moved, (f"docs/BENCHMARKS.md measured {commit[:12]}, and since then "
                       f"{len(moved)} benchmarked file(s) changed ({', '.join(moved[:5])}): "
                       "rerun make bench and commit the file")


def test_every_quoted_figure_has_its_section_and_none_failed() -> None:
    measured = _measured()
    for name in SECTIONS:
        start = measured.find(f"### {name}\n")
        assert start >= 0, f"docs/BENCHMARKS.md has no section {name!r}: rerun make bench"
        block = measured[start:].split("```", 2)[1]
        assert '"error"' not in block, f"{name}: the benchmark failed in the committed run"
