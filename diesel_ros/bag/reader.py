"""Reading a bag's raw messages with ``rosbags``, every failure turned into a BagError.

``rosbags`` does the parsing (and checks each topic's type hash against its schema); this
module checks first what it reports badly (a missing metadata.yaml, an MCAP file cut
short by a kill) and wraps whatever escapes from deep inside a damaged file, so callers
see one clear line naming the bag and what to do.
"""

from __future__ import annotations

import os
from collections.abc import Collection, Generator, Iterator
from contextlib import contextmanager, suppress
from pathlib import Path
from typing import NamedTuple

from rosbags.highlevel import AnyReader

from .errors import BagError, CorruptBagError, ReaderError, TruncatedBagError
from .metadata import METADATA_FILE, load_metadata_file

MCAP_MAGIC = b"\x89MCAP0\r\n"


class RawMessage(NamedTuple):
    """One stored message: topic, type name, log time (ns) and its CDR bytes."""

    topic: str
    msgtype: str
    log_time_ns: int
    data: bytes


def bag_files(path: str | os.PathLike[str]) -> tuple[Path, list[Path]]:
    """The bag directory and its MCAP files, after checking the bag is complete.

    Raises :class:`CorruptBagError` for a .mcap file that is not MCAP at all (checked
    first: no recovery can help it), :class:`TruncatedBagError` for a bag whose recorder
    never closed it (no metadata.yaml, or an MCAP file without its footer) and
    :class:`ReaderError` for a path that is not a bag.
    """
    directory = Path(path)
    if not directory.exists():
        raise ReaderError(f"bag {directory} does not exist")
    if not directory.is_dir():
        raise ReaderError(f"bag {directory} is not a directory (a rosbag2 bag is a folder)")
    if not (directory / METADATA_FILE).exists() and not any(directory.glob("*.mcap")):
        raise ReaderError(f"{directory} is not a bag: no {METADATA_FILE} and no .mcap file")
    check_mcap_magic(directory, sorted(directory.glob("*.mcap")))
    info = load_metadata_file(directory)
    files = [directory / Path(str(name)).name for name in info["relative_file_paths"]]
    for file in files:
        if not file.exists():
            raise ReaderError(f"bag {directory}: {file.name} listed in {METADATA_FILE} is missing")
        if not _ends_with_magic(file):
            raise TruncatedBagError(
                f"bag {directory}: {file.name} ends early (cut, or the recorder was killed); "
                f"run `diesel-ros bag recover {directory}`"
            )
    return directory, files


def check_mcap_magic(directory: Path, files: list[Path]) -> None:
    """:class:`CorruptBagError` for the first file that does not start as MCAP does."""
    for file in files:
        with file.open("rb") as stream:
            head = stream.read(len(MCAP_MAGIC))
        if head != MCAP_MAGIC:
            what = "is empty" if not head else "does not start with the MCAP magic bytes"
            raise CorruptBagError(f"bag {directory}: {file.name} is not an MCAP file ({what})")


def _ends_with_magic(file: Path) -> bool:
    with file.open("rb") as stream:
        size = stream.seek(0, os.SEEK_END)
        if size < 2 * len(MCAP_MAGIC):
            return False
        stream.seek(size - len(MCAP_MAGIC))
        return stream.read() == MCAP_MAGIC


@contextmanager
def open_bag(path: str | os.PathLike[str]) -> Iterator[AnyReader]:
    """An open ``rosbags`` AnyReader on a checked bag; errors inside become BagErrors."""
    directory, _ = bag_files(path)
    try:
        reader = AnyReader([directory])
        reader.open()
    except BagError:
        raise
    except Exception as exc:  # rosbags' and its parsers' errors: all mean a damaged bag
        raise CorruptBagError(f"bag {directory} cannot be opened: {_reason(exc)}") from exc
    try:
        yield reader
    except BagError:
        raise
    except Exception as exc:
        raise CorruptBagError(f"bag {directory} is damaged: {_reason(exc)}") from exc
    finally:
        # Closing a damaged bag may fail too; that must not hide the real error.
        with suppress(Exception):
            reader.close()


def _reason(exc: BaseException) -> str:
    text = str(exc).strip()
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def iter_raw(
    path: str | os.PathLike[str], topics: Collection[str] | None = None
) -> Generator[RawMessage, None, None]:
    """Yield a bag's messages in log-time order (file order for equal times), undecoded.

    ``topics`` restricts to those topics; asking for a topic the bag lacks is a
    :class:`ReaderError` that lists what the bag has.
    """
    with open_bag(path) as reader:
        connections = reader.connections
        if topics is not None:
            wanted = set(topics)
            present = {c.topic for c in connections}
            if missing := sorted(wanted - present):
                raise ReaderError(
                    f"bag {path} has no topic {', '.join(missing)}; "
                    f"it has {', '.join(sorted(present))}"
                )
            connections = [c for c in connections if c.topic in wanted]
        if not connections:
            return
        for connection, log_time, data in reader.messages(connections=connections):
            yield RawMessage(connection.topic, connection.msgtype, log_time, bytes(data))
