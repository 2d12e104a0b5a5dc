"""The one progress reporter: counts at tenths, messages as lines, on stderr only."""

from __future__ import annotations

import pytest

from diesel_ros.progress import Progress, Report


def test_a_count_prints_at_each_tenth_and_at_the_end(capsys: pytest.CaptureFixture[str]) -> None:
    report = Progress("record", 20)
    assert [report(k) for k in range(21)] == list(range(21))  # usable inline
    out, err = capsys.readouterr()
    assert out == ""
    lines = err.splitlines()
    assert lines[0] == "record: 2/20 (10 %)" and lines[-1] == "record: 20/20 (100 %)"
    assert len(lines) == 10


def test_a_message_is_one_line_with_the_label_or_bare(capsys: pytest.CaptureFixture[str]) -> None:
    say: Report = Progress("fit")
    say("candidate 1")
    Progress()("plain line")
    assert capsys.readouterr().err.splitlines() == ["fit: candidate 1", "plain line"]


def test_a_repeated_count_is_not_printed_twice(capsys: pytest.CaptureFixture[str]) -> None:
    report = Progress("loop", 3)
    for k in (3, 3, 4):
        report(k)
    assert capsys.readouterr().err.splitlines() == ["loop: 3/3 (100 %)", "loop: 4/3 (133 %)"]
