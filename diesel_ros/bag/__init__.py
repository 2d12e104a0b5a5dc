"""Recording and reading rosbag2 bags (a directory: metadata.yaml + one MCAP file), ROS-free.

The recorder and player nodes are thin wrappers around this package: ``BagWriter``
writes what the recorder receives (serialized CDR, chunked, compressed, every closed
chunk flushed so a killed recorder loses at most its open chunk), ``recover`` rebuilds a
killed bag, ``iter_raw`` feeds the player, ``bag_info`` backs ``diesel-ros bag info``,
and ``read_signals`` hands identification (paper section 2) its signals as numpy arrays
on the k*Ts grid, refusing a bag with a missing or duplicated sample. Every failure is
a ``BagError`` whose message names the bag and what to do.
"""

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
