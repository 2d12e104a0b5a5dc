"""A tiny CDR codec for the few fixed-size messages ROS-free code writes and reads.

std_msgs/msg/Float64, std_msgs/msg/Int64 and rosgraph_msgs/msg/Clock are a 4-byte
encapsulation header (``00 01 00 00``: plain CDR, little endian) followed by fixed-size
fields, so a struct format is the whole codec. Tests and the sample-bag maker write bags
with it, the signal reader decodes millions of samples with it, without rclpy or a
typestore, and the recorder sends its acknowledgment with it.
"""

from __future__ import annotations

import struct

_HEADER_LE = b"\x00\x01\x00\x00"
_FLOAT64_LE = struct.Struct("<4xd")
_FLOAT64_BE = struct.Struct(">4xd")
_CLOCK_LE = struct.Struct("<4xiI")
_INT64_LE = struct.Struct("<q")
_INT64_BE = struct.Struct(">q")
_CLOCK_BE = struct.Struct(">4xiI")

#: Length of a serialized Float64 (header + one double at offset 0 of the body).
FLOAT64_SIZE = 12


def encode_float64(value: float) -> bytes:
    """Serialize a std_msgs/msg/Float64 exactly as rclpy does (little-endian CDR)."""
    return _HEADER_LE + struct.pack("<d", value)


def encode_int64(value: int) -> bytes:
    """Serialize a std_msgs/msg/Int64 (the recorder's ack, published without a message)."""
    return _HEADER_LE + _INT64_LE.pack(value)


def decode_int64(raw: bytes) -> int:
    """Deserialize a std_msgs/msg/Int64 (the ack, read raw by the engine); ``ValueError``."""
    if len(raw) < 12 or raw[0] != 0 or raw[1] not in (0, 1):
        raise ValueError(f"not a CDR std_msgs/msg/Int64 ({len(raw)} bytes)")
    value: int = (_INT64_LE if raw[1] else _INT64_BE).unpack_from(raw, 4)[0]
    return value


def decode_float64(raw: bytes) -> float:
    """Deserialize a std_msgs/msg/Float64; raises ``ValueError`` on a malformed buffer."""
    if len(raw) < FLOAT64_SIZE or raw[0] != 0 or raw[1] not in (0, 1):
        raise ValueError(f"not a CDR std_msgs/msg/Float64 ({len(raw)} bytes)")
    value: float = (_FLOAT64_LE if raw[1] else _FLOAT64_BE).unpack_from(raw)[0]
    return value


def encode_clock(time_ns: int) -> bytes:
    """Serialize a rosgraph_msgs/msg/Clock holding ``time_ns`` nanoseconds."""
    sec, nanosec = divmod(int(time_ns), 1_000_000_000)
    return _HEADER_LE + struct.pack("<iI", sec, nanosec)


def decode_clock(raw: bytes) -> int:
    """Deserialize a rosgraph_msgs/msg/Clock to nanoseconds; ``ValueError`` when malformed."""
    if len(raw) < 12 or raw[0] != 0 or raw[1] not in (0, 1):
        raise ValueError(f"not a CDR rosgraph_msgs/msg/Clock ({len(raw)} bytes)")
    sec: int
    nanosec: int
    sec, nanosec = (_CLOCK_LE if raw[1] else _CLOCK_BE).unpack_from(raw)
    return sec * 1_000_000_000 + nanosec
