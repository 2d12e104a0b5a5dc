"""The one progress reporter: a live bar on a terminal, plain lines elsewhere, on stderr."""

from __future__ import annotations

import fcntl
import io
import os
import pty
import re
import struct
import subprocess
import sys
import termios
from pathlib import Path

import pytest

from diesel_ros.progress import Progress, Report, expect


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


def test_expect_leaves_plain_lines_alone_and_other_reporters_untouched(
        capsys: pytest.CaptureFixture[str]) -> None:
    lines: list[str] = []
    expect(lines.append, 3)  # not a Progress: nothing happens
    say = Progress("fit")
    expect(say, 2, "fits")
    say("one")
    say("two")
    assert lines == [] and capsys.readouterr().err.splitlines() == ["fit: one", "fit: two"]
    with pytest.raises(ValueError, match="count >= 0"):
        say.expect(-1)
    with pytest.raises(TypeError, match="count"):
        say(1.5)  # type: ignore[call-overload]


def test_a_forced_bar_counts_expected_messages_and_prints_them_above() -> None:
    stream = io.StringIO()
    say = Progress("compare", stream=stream, bar=True)
    expect(say, 2, "runs")
    say("[run 1/2] a")
    assert say._bar is not None and say._bar.n == 1
    say("[run 2/2] b")
    assert say._bar is None  # closed at its total
    text = stream.getvalue()
    assert "compare: [run 1/2] a\n" in text and "runs: 100%" in text and "2/2" in text


_BAR_SCRIPT = """
import time
from diesel_ros.progress import Progress
report = Progress("record", 40)
for k in range(41):
    report(k)
    time.sleep(0.01)
"""


def _through_a_pty(code: str, columns: int = 100) -> str:
    """stderr of ``python -c code`` when it is a terminal (a pseudo-terminal here)."""
    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, columns, 0, 0))
    env = dict(os.environ, COLUMNS="100", PYTHONPATH=str(Path(__file__).parents[1]))
    proc = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.DEVNULL,
                            stdout=subprocess.DEVNULL, stderr=slave, env=env)
    os.close(slave)
    chunks = []
    while True:
        try:
            data = os.read(master, 4096)
        except OSError:  # the child closed the terminal
            break
        if not data:
            break
        chunks.append(data)
    os.close(master)
    assert proc.wait(timeout=60) == 0
    return b"".join(chunks).decode(errors="replace")


def test_on_a_terminal_a_count_is_a_live_bar_with_rate_and_time_left() -> None:
    out = _through_a_pty(_BAR_SCRIPT)
    assert "\r" in out  # redrawn in place, not one line per tenth
    assert "record: 2/20" not in out and "(10 %)" not in out
    final = out.replace("\r\n", "\n").split("\r")[-1]
    assert "record: 100%" in final and "40/40" in final
    assert "/s]" in final  # the rate
    assert re.search(r"\[\d\d:\d\d<\d\d:\d\d", out)  # elapsed < time left


def test_a_terminal_without_a_width_still_gets_a_bar() -> None:
    assert "40/40" in _through_a_pty(_BAR_SCRIPT, columns=0)


def test_off_a_terminal_the_same_count_is_plain_lines() -> None:
    done = subprocess.run([sys.executable, "-c", _BAR_SCRIPT], capture_output=True, text=True,
                          env=dict(os.environ, PYTHONPATH=str(Path(__file__).parents[1])),
                          timeout=60, check=True)
    assert done.stderr.splitlines()[0] == "record: 4/40 (10 %)" and "\r" not in done.stderr
