"""Bags with mutated bytes and cut short: the reader, ``bag info`` and ``bag recover``.

The seed is real: the first samples of the shipped validation bag, every message copied
as recorded, rewritten by the project's BagWriter in small chunks (so that a cut or a
flipped byte can land in any of several). Each case ends in a result or one
:class:`BagError`; a recovered bag reads back as a prefix of the seed's samples, and
recovery leaves no staging directory behind.
"""

from __future__ import annotations

import shutil
from contextlib import suppress
from pathlib import Path

import numpy as np
import pytest
from fuzzing import case_limits, examples, mutated_bytes
from hypothesis import given
from hypothesis import strategies as st

from diesel_ros.bag import BagError, BagWriter, bag_info, iter_raw, read_signals, recover
from diesel_ros.bag.metadata import METADATA_FILE

ROOT = Path(__file__).resolve().parents[2]
SAMPLES = 40


@pytest.fixture(scope="module")
def seed(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A bag of the first SAMPLES samples of bags/validation, in chunks of 5 samples or less."""
    path = tmp_path_factory.mktemp("seed") / "bag"
    ts_ns = 100_000_000
    # chunks by the interval alone (the writer's default also closes tiny early chunks)
    with BagWriter(path, chunk_interval_ns=5 * ts_ns, sample_time_ns=ts_ns,
                   max_open_fraction=None) as writer:
        ids: dict[str, int] = {}
        for message in iter_raw(ROOT / "bags" / "validation"):
            if message.log_time_ns >= SAMPLES * ts_ns:
                break
            if message.topic not in ids:
                ids[message.topic] = writer.add_connection(message.topic, message.msgtype)
            writer.write(ids[message.topic], message.log_time_ns, message.data)
    return path


@pytest.fixture(scope="module")
def seed_signals(seed: Path) -> dict[str, np.ndarray]:
    data = read_signals(seed)
    assert data.n_samples == SAMPLES  # the seed is intact, so refusals below mean damage
    assert bag_info(seed).chunk_count >= SAMPLES // 5  # a cut can land in any of them
    return data.signals


def _case(tmp_path: Path, seed: Path) -> Path:
    case = tmp_path / "bag"
    shutil.rmtree(case, ignore_errors=True)
    return shutil.copytree(seed, case)


def _mcap(case: Path) -> Path:
    return case / "bag_0.mcap"


def _read_all(case: Path) -> dict[str, np.ndarray] | None:
    """Both readers on ``case`` (read_signals reads through iter_raw): the signals, or None
    when a BagError refused the bag."""
    with case_limits():
        with suppress(BagError):
            bag_info(case)
        try:
            return read_signals(case).signals
        except BagError:
            return None


def _is_prefix(got: dict[str, np.ndarray], want: dict[str, np.ndarray]) -> None:
    """``got`` is the seed's first samples: the same values, one length for every topic.

    A cut inside the first sample may leave topics without any message: those are absent.
    """
    assert got and set(got) <= set(want)
    lengths = {len(v) for v in got.values()}
    assert len(lengths) == 1
    n = lengths.pop()
    for name, values in got.items():
        np.testing.assert_array_equal(values, want[name][:n])


@examples(20)
@given(data=st.data())
def test_mutated_mcap_bytes_read_or_are_refused(tmp_path: Path, seed: Path,
                                                data: st.DataObject) -> None:
    case = _case(tmp_path, seed)
    _mcap(case).write_bytes(data.draw(mutated_bytes(_mcap(case).read_bytes())))
    signals = _read_all(case)
    if signals is not None:  # a flipped payload byte is a different number, still a sample
        assert len({len(v) for v in signals.values()}) == 1


@examples(16)
@given(data=st.data())
def test_mutated_metadata_reads_or_is_refused(tmp_path: Path, seed: Path,
                                              data: st.DataObject) -> None:
    case = _case(tmp_path, seed)
    meta = case / METADATA_FILE
    meta.write_bytes(data.draw(mutated_bytes(meta.read_bytes())))
    _read_all(case)


def _recover(case: Path) -> bool:
    """Recover ``case``: True if it did, False on a BagError; never a staging leftover."""
    with case_limits():
        try:
            recover(case)
            done = True
        except BagError:
            done = False
    assert sorted(p.name for p in case.parent.iterdir()) == ["bag"], "staging left behind"
    return done


@examples(16)
@given(cut=st.floats(0.0, 1.0), killed=st.booleans())
def test_a_cut_bag_recovers_to_a_prefix_of_its_samples(tmp_path: Path, seed: Path,
                                                       seed_signals, cut: float,
                                                       killed: bool) -> None:
    """A recorder killed (no metadata.yaml) or a file cut: recover keeps whole chunks."""
    case = _case(tmp_path, seed)
    raw = _mcap(case).read_bytes()
    _mcap(case).write_bytes(raw[: round(cut * len(raw))])
    if killed:
        (case / METADATA_FILE).unlink()
    if not _recover(case):
        return
    signals = _read_all(case)
    if signals is not None:
        _is_prefix(signals, seed_signals)


@examples(14)
@given(data=st.data())
def test_mutated_bags_recover_or_are_refused(tmp_path: Path, seed: Path,
                                             data: st.DataObject) -> None:
    case = _case(tmp_path, seed)
    _mcap(case).write_bytes(data.draw(mutated_bytes(_mcap(case).read_bytes(), head=600)))
    if _recover(case):
        _read_all(case)  # what recovery wrote reads, or is refused as damaged


@examples(4)
@given(data=st.data(), command=st.sampled_from(["info", "recover"]))
def test_bag_commands_print_one_error_line(tmp_path: Path, seed: Path, capsys,
                                           data: st.DataObject, command: str) -> None:
    """``diesel-ros bag info|recover`` on a damaged bag: exit 0, or one error line and 2."""
    from diesel_ros.cli import main

    case = _case(tmp_path, seed)
    _mcap(case).write_bytes(data.draw(mutated_bytes(_mcap(case).read_bytes(), head=64)))
    capsys.readouterr()
    with case_limits(30):
        code = main(["bag", command, str(case)])
    err = capsys.readouterr().err
    assert "Traceback" not in err, err
    if code != 0:
        lines = err.strip().splitlines()
        assert code == 2 and len(lines) == 1 and lines[0].startswith("error: "), (code, err)
