"""Small outputs that appear complete or not at all: models, metrics, predictions.

A model directory, a metrics file or a prediction CSV is worthless half written, and is
cheap to write again, so it is written aside and renamed into place: a crash, an error or
Ctrl-C leaves the old output (or none), never a mix. One helper does this for every
writer (``diesel-ros fit``, ``simulate`` and the commands' output directories).

Recordings are the opposite case and do not come here: a bag is the only copy of a long
run, so it is written where the user named it from the first message and recovered in
place after a crash (``diesel-ros bag recover``), as rosbag2 does.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path

__all__ = ["atomic_directory", "write_atomic"]


@contextlib.contextmanager
def atomic_directory(target: Path | str, *, merge: bool = False,
                     replaceable: Callable[[Path], None] | None = None) -> Iterator[Path]:
    """Yield an empty staging directory beside ``target``; put it in place on success.

    Args:
        target: The directory to produce. Its parent is created when missing.
        merge: Keep what ``target`` already holds: each entry written replaces only its
            namesake there. Without it (the default) the whole of ``target`` is replaced.
        replaceable: Called with an existing ``target`` before anything moves; raises when
            that directory must not be replaced (not one of ours, say).

    The staging directory is on the same file system as ``target`` (a sibling named
    ``.NAME.*.partial``), so the final move is a rename. Whatever escapes the ``with``
    block, an interrupt included, removes the staging directory and leaves ``target`` as
    it was.
    """
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".partial",
                                    dir=target.parent))
    try:
        yield staging
        if replaceable is not None and (target.exists() or target.is_symlink()):
            replaceable(target)
        if merge:
            _merge(staging, target)
        else:
            _replace(staging, target)
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def _replace(new: Path, target: Path) -> None:
    """Rename ``new`` to ``target``; an old ``target`` goes aside first, then away."""
    if target.is_dir() and not target.is_symlink():
        old = target.with_name(f".{target.name}.old-{os.getpid()}")
        shutil.rmtree(old, ignore_errors=True)
        os.replace(target, old)
        os.replace(new, target)
        shutil.rmtree(old, ignore_errors=True)
        return
    if target.exists() or target.is_symlink():
        target.unlink()
    os.replace(new, target)


def _merge(new: Path, target: Path) -> None:
    """Rename each entry of ``new`` over its namesake in ``target`` (others are kept)."""
    if target.exists() and not target.is_dir():
        raise NotADirectoryError(f"{target} exists and is not a directory")
    target.mkdir(exist_ok=True)
    for entry in sorted(new.iterdir()):
        dest = target / entry.name
        if dest.is_dir() and not dest.is_symlink():
            _replace(entry, dest)
        else:
            os.replace(entry, dest)


def write_atomic(path: Path | str, data: str | bytes) -> Path:
    """Write one file through a sibling temporary file and a rename: whole or absent.

    For a small result written into a directory that is itself written in place (a
    sweep's metrics.json beside its bags): a kill mid-write leaves the old file or none.
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".partial", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data.encode("utf-8") if isinstance(data, str) else data)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    return path
