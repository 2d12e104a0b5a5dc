"""Recording and reading rosbag2 bags (a directory: metadata.yaml + one MCAP file), ROS-free.

The recorder and player nodes are thin wrappers around this package: ``BagWriter``
writes what the recorder receives (serialized CDR, chunked, compressed, every closed
chunk flushed so a killed recorder loses at most its open chunk), ``recover`` rebuilds a
killed bag, ``iter_raw`` feeds the player, ``bag_info`` backs ``diesel-ros bag info``,
and ``read_signals`` hands identification (paper section 2) its signals as numpy arrays
on the k*Ts grid, refusing a bag with a missing or duplicated sample. Every failure is
a ``BagError`` whose message names the bag and what to do.

Each name is imported on first use (diesel_ros.lazy): the recorder node needs the writer
alone, and the readers pull in rosbags (ruamel.yaml, importlib.metadata), which was a
third of its start-up.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from diesel_ros.lazy import make_lazy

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

#: public name -> the submodule that defines it.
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

make_lazy(__name__, _SOURCES)
