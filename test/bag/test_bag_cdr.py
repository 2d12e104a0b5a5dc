"""The tiny CDR codec writes exactly what rclpy serializes."""

from __future__ import annotations

import struct

import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64, Int64

from diesel_ros.bag import decode_float64, encode_clock, encode_float64
from diesel_ros.bag.cdr import decode_clock, decode_int64, encode_int64


@pytest.mark.parametrize("value", [0.0, -1.5, 1234.5678, float("inf"), 5e-324])
def test_float64_matches_rclpy(value: float) -> None:
    assert encode_float64(value) == serialize_message(Float64(data=value))
    assert decode_float64(serialize_message(Float64(data=value))) == value


def test_float64_big_endian_is_decoded() -> None:
    assert decode_float64(b"\x00\x00\x00\x00" + struct.pack(">d", 2.5)) == 2.5


def test_malformed_float64_is_a_value_error() -> None:
    with pytest.raises(ValueError):
        decode_float64(b"\x00\x01\x00")


def test_clock_matches_rclpy() -> None:
    msg = Clock()
    msg.clock.sec, msg.clock.nanosec = 12, 300_000_000
    assert encode_clock(12_300_000_000) == serialize_message(msg)
    assert decode_clock(serialize_message(msg)) == 12_300_000_000
    back = deserialize_message(encode_clock(7), Clock)
    assert (back.clock.sec, back.clock.nanosec) == (0, 7)


@pytest.mark.parametrize("value", [0, -1, 123_456_789_000, 2**63 - 1, -(2**63)])
def test_int64_matches_rclpy(value: int) -> None:
    """The recorder's ack goes out as these bytes: the engine must read what was sent."""
    assert encode_int64(value) == serialize_message(Int64(data=value))
    assert deserialize_message(encode_int64(value), Int64).data == value
    assert decode_int64(serialize_message(Int64(data=value))) == value  # the engine reads raw


def test_int64_big_endian_and_malformed() -> None:
    assert decode_int64(b"\x00\x00\x00\x00" + struct.pack(">q", -5)) == -5
    with pytest.raises(ValueError, match="Int64"):
        decode_int64(b"\x00\x01\x00\x00\x01")
