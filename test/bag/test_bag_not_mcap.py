"""A .mcap file that is not MCAP at all is named as such up front, by info and recover."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from diesel_ros.bag import BagError, bag_info, read_signals, recover
from diesel_ros.cli import main


@pytest.mark.parametrize("content", [os.urandom(4096), b"", b"\x89MC"])
def test_random_bytes_are_not_an_mcap_file(tmp_path: Path, content: bytes, capsys) -> None:
    bag = tmp_path / "bag"
    bag.mkdir()
    (bag / "bag_0.mcap").write_bytes(content)
    for read in (bag_info, read_signals, recover):
        with pytest.raises(BagError, match=r"bag_0\.mcap is not an MCAP file"):
            read(bag)
    for tool in ("info", "recover"):
        capsys.readouterr()
        assert main(["bag", tool, str(bag)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "is not an MCAP file" in err[0] and "recover" not in err[0]
