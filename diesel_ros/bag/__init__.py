"""Recording and reading rosbag2 bags (a directory: metadata.yaml + one MCAP file), ROS-free.

The recorder and player nodes are thin wrappers around this package: ``BagWriter``
writes what the recorder receives (serialized CDR, chunked, compressed, every closed
chunk flushed so a killed recorder loses at most its open chunk), ``recover`` rebuilds a
killed bag, ``iter_raw`` feeds the player, ``bag_info`` backs ``diesel-ros bag info``,
and ``read_signals`` hands identification (paper section 2) its signals as numpy arrays
on the k*Ts grid, refusing a bag with a missing or duplicated sample. Every failure is
a ``BagError`` whose message names the bag and what to do.


Every name below is imported on first use (PEP 562), not with the package: a recorder
node needs the writer alone, and the readers pull in rosbags (ruamel.yaml, importlib.metadata),
which was a third of the recorder's start-up. ``from diesel_ros.bag import X`` reads the
same as before.
"""

from __future__ import annotations

import importlib
import sys
import types
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .cdr import decode_float64, encode_clock, encode_float64
    from .errors import (
        BagError,
        CorruptBagError,
        ReaderError,
        SampleError,
        TruncatedBagError,
        WriterError,
    )
    from .info import BagInfo, TopicInfo, bag_info
    from .msgtypes import KNOWN_TYPES, MessageType, message_type
    from .qos import Qos, qos_yaml
    from .reader import RawMessage, iter_raw
    from .recover import RecoverReport, bag_directories, recover
    from .signals import BagSignals, read_signals, write_signals
    from .writer import BagWriter

#: name -> the submodule that defines it.
_SOURCES: dict[str, str] = {
    "KNOWN_TYPES": "msgtypes",
    "BagError": "errors",
    "BagInfo": "info",
    "BagSignals": "signals",
    "BagWriter": "writer",
    "CorruptBagError": "errors",
    "MessageType": "msgtypes",
    "Qos": "qos",
    "RawMessage": "reader",
    "ReaderError": "errors",
    "RecoverReport": "recover",
    "SampleError": "errors",
    "TopicInfo": "info",
    "TruncatedBagError": "errors",
    "WriterError": "errors",
    "bag_directories": "recover",
    "bag_info": "info",
    "decode_float64": "cdr",
    "encode_clock": "cdr",
    "encode_float64": "cdr",
    "iter_raw": "reader",
    "message_type": "msgtypes",
    "qos_yaml": "qos",
    "read_signals": "signals",
    "recover": "recover",
    "write_signals": "signals",
}

__all__ = [
    "KNOWN_TYPES",
    "BagError",
    "BagInfo",
    "BagSignals",
    "BagWriter",
    "CorruptBagError",
    "MessageType",
    "Qos",
    "RawMessage",
    "ReaderError",
    "RecoverReport",
    "SampleError",
    "TopicInfo",
    "TruncatedBagError",
    "WriterError",
    "bag_directories",
    "bag_info",
    "decode_float64",
    "encode_clock",
    "encode_float64",
    "iter_raw",
    "message_type",
    "qos_yaml",
    "read_signals",
    "recover",
    "write_signals",
]


class _Package(types.ModuleType):
    """This package, whose exported names win over its submodules of the same name.

    Importing ``diesel_ros.bag.recover`` (the module) binds it as this package's
    ``recover`` attribute, which would hide the function ``recover`` that ``from
    diesel_ros.bag import recover`` promises; the eager imports this replaces bound the
    function last. Here the binding of such a submodule binds its namesake instead.
    """

    def __setattr__(self, name: str, value: object) -> None:
        if isinstance(value, types.ModuleType) and _SOURCES.get(name) == name:
            value = getattr(value, name)
        super().__setattr__(name, value)


def __getattr__(name: str) -> Any:
    """Import the submodule that defines ``name`` (once: the name is then cached here)."""
    try:
        module = _SOURCES[name]
    except KeyError:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}") from None
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    """The public names, imported or not (for completion and ``dir()``)."""
    return sorted(set(globals()) | set(_SOURCES))


sys.modules[__name__].__class__ = _Package
