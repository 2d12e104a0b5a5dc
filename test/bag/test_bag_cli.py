"""``diesel-ros bag info`` and ``bag recover``: output, and one error line with exit 2."""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from diesel_ros.bag import write_signals
from diesel_ros.cli import bag as bag_cli


def _run(*argv: str) -> int:
    parser = argparse.ArgumentParser(prog="diesel-ros")
    bag_cli.register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(list(argv))
    return args.func(args)


@pytest.fixture
def bag(tmp_path: Path) -> Path:
    return write_signals(
        tmp_path / "run", {"speed": np.arange(20.0), "pump_position": np.ones(20)},
        sample_time=0.1, compression="lz4",
    )


def test_info_lists_topics_counts_compression_and_sample_time(
    bag: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert _run("bag", "info", str(bag)) == 0
    out = capsys.readouterr().out
    assert "/engine/speed" in out and "std_msgs/msg/Float64" in out
    assert "Messages:       40" in out and "Duration:       1.900000 s" in out
    assert "lz4" in out and "Sample time:    0.1 s" in out
    assert _run("bag", "info", "--json", str(bag)) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["sample_time"] == 0.1 and data["message_count"] == 40


def test_recover_after_a_kill(bag: Path, capsys: pytest.CaptureFixture[str]) -> None:
    mcap = bag / "run_0.mcap"
    mcap.write_bytes(mcap.read_bytes()[:-100])
    (bag / "metadata.yaml").unlink()
    assert _run("bag", "info", str(bag)) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "bag recover" in err
    assert _run("bag", "recover", str(bag)) == 0
    assert "rebuilt with 40 messages" in capsys.readouterr().out
    assert _run("bag", "info", str(bag)) == 0


def test_errors_are_one_line_and_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert _run("bag", "info", str(tmp_path / "missing")) == 2
    assert _run("bag", "recover", str(tmp_path / "missing")) == 2
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 2 and all(line.startswith("error: ") for line in lines)
    shutil.rmtree(tmp_path)


def test_the_lead_parser_dispatches_bag() -> None:
    from diesel_ros import cli

    args = cli.build_parser().parse_args(["bag", "info", "x"])
    assert args.func is bag_cli.run_info
