"""Small outputs appear whole or not at all (diesel_ros.outputs)."""

from __future__ import annotations

from pathlib import Path

import pytest

from diesel_ros.outputs import atomic_directory, write_atomic


def _tree(root: Path) -> list[str]:
    return sorted(str(p.relative_to(root)) for p in root.rglob("*"))


def test_replace_puts_the_new_directory_whole(tmp_path: Path) -> None:
    target = tmp_path / "model"
    with atomic_directory(target) as tmp:
        assert tmp.parent == tmp_path and tmp.name.startswith(".model.") and not target.exists()
        (tmp / "model.json").write_text("{}")
    assert _tree(tmp_path) == ["model", "model/model.json"]
    with atomic_directory(target) as tmp:
        (tmp / "weights.safetensors").write_bytes(b"x")
    assert _tree(tmp_path) == ["model", "model/weights.safetensors"]  # the old one is gone


@pytest.mark.parametrize("error", [KeyboardInterrupt, ValueError])
def test_an_error_leaves_the_old_target_and_no_staging(tmp_path: Path,
                                                      error: type[BaseException]) -> None:
    target = tmp_path / "model"
    target.mkdir()
    (target / "model.json").write_text("old")
    with pytest.raises(error), atomic_directory(target) as tmp:
        (tmp / "model.json").write_text("half")
        raise error
    assert _tree(tmp_path) == ["model", "model/model.json"]
    assert (target / "model.json").read_text() == "old"


def test_merge_keeps_the_other_files(tmp_path: Path) -> None:
    target = tmp_path / "sim"
    target.mkdir()
    (target / "notes.txt").write_text("mine")
    (target / "prediction.csv").write_text("old")
    with atomic_directory(target, merge=True) as tmp:
        (tmp / "prediction.csv").write_text("new")
        (tmp / "figures").mkdir()
        (tmp / "figures" / "a.png").write_bytes(b"png")
    assert (target / "notes.txt").read_text() == "mine"
    assert (target / "prediction.csv").read_text() == "new"
    assert _tree(tmp_path) == ["sim", "sim/figures", "sim/figures/a.png", "sim/notes.txt",
                               "sim/prediction.csv"]


def test_merge_into_a_file_is_refused(tmp_path: Path) -> None:
    (tmp_path / "sim").write_text("not a directory")
    with pytest.raises(NotADirectoryError), atomic_directory(tmp_path / "sim", merge=True) as t:
        (t / "prediction.csv").write_text("new")
    assert _tree(tmp_path) == ["sim"]


def test_replaceable_may_refuse_a_foreign_target(tmp_path: Path) -> None:
    target = tmp_path / "photos"
    target.mkdir()
    (target / "holiday.jpg").write_bytes(b"jpg")

    def ours(path: Path) -> None:
        if not (path / "model.json").exists():
            raise FileExistsError(f"{path} is not a model directory")

    with pytest.raises(FileExistsError, match="not a model"), \
            atomic_directory(target, replaceable=ours) as tmp:
        (tmp / "model.json").write_text("{}")
    assert _tree(tmp_path) == ["photos", "photos/holiday.jpg"]


def test_write_atomic_replaces_a_file_whole(tmp_path: Path) -> None:
    path = tmp_path / "metrics.json"
    path.write_text("old")
    write_atomic(path, '{"runs": []}')
    assert path.read_text() == '{"runs": []}'
    write_atomic(path, b"\x00bytes")
    assert path.read_bytes() == b"\x00bytes"
    assert _tree(tmp_path) == ["metrics.json"]
