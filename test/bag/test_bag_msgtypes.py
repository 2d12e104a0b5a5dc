"""The registry's type hashes are right: rosbags refuses a bag whose hash is wrong."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from diesel_ros.bag import KNOWN_TYPES, WriterError, message_type

SHARE = Path(sys.prefix) / "share"


def _wheel_hash(name: str) -> str:
    pkg, _, typ = name.split("/")
    description = json.loads((SHARE / pkg / "msg" / f"{typ}.json").read_text())
    return next(h["hash_string"] for h in description["type_hashes"] if h["type_name"] == name)


@pytest.mark.parametrize("name", sorted(KNOWN_TYPES))
def test_hash_matches_the_installed_wheels(name: str) -> None:
    assert KNOWN_TYPES[name].type_hash == _wheel_hash(name)


@pytest.mark.parametrize("name", sorted(KNOWN_TYPES))
def test_hash_matches_rosbags_computation_from_our_definition(name: str) -> None:
    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(KNOWN_TYPES[name].definition, name))
    assert store.hash_rihs01(name) == KNOWN_TYPES[name].type_hash


@pytest.mark.parametrize("name", sorted(KNOWN_TYPES))
def test_mcap_ros2_parses_our_definition(name: str) -> None:
    from mcap_ros2._dynamic import generate_dynamic

    assert name.split("/")[-1] in " ".join(generate_dynamic(name, KNOWN_TYPES[name].definition))


def test_unknown_type_is_looked_up_in_the_share_folders() -> None:
    found = message_type("std_msgs/msg/UInt32MultiArray")
    assert found.type_hash == _wheel_hash("std_msgs/msg/UInt32MultiArray")
    assert "MSG: std_msgs/MultiArrayLayout" in found.definition
    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(found.definition, found.name))
    assert store.hash_rihs01(found.name) == found.type_hash


def test_a_type_nowhere_to_be_found_is_a_writer_error() -> None:
    with pytest.raises(WriterError, match="unknown message type"):
        message_type("no_such_pkg/msg/Nothing")
