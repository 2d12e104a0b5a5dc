"""The message types diesel_ros records, with the schema text and type hash a bag needs.

A rosbag2 MCAP channel carries its type's ``ros2msg`` definition (dependencies appended
after a line of 80 ``=`` and ``MSG: pkg/Type``, the form ``rosbags`` and
``mcap-ros2-support`` parse) and its RIHS01 type hash, which ``rosbags`` recomputes and
compares. The definitions below hold only the fields: comments do not enter the hash.
Each hash was checked against the ``type_hashes`` that the installed ROS 2 Kilted wheels
ship (``share/<pkg>/msg/<Type>.json``) and against ``rosbags``' own RIHS01 computation;
test/bag/test_bag_msgtypes.py repeats both checks. Types outside this table are looked
up in those same share folders, so the recorder can still record an unexpected type.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

from .errors import WriterError

_SEPARATOR = "=" * 80


@dataclass(frozen=True)
class MessageType:
    """One message type as a bag stores it.

    ``definition`` is the full ``ros2msg`` schema text including dependencies;
    ``type_hash`` is the ``RIHS01_<sha256>`` string rosbag2 writes as ``type_description_hash``.
    """

    name: str
    definition: str
    type_hash: str


def _definition(main: str, *deps: tuple[str, str]) -> str:
    """Join a main definition and its (``pkg/Type``, fields) dependencies as ros2msg text."""
    parts = [main.strip() + "\n"]
    for dep_name, fields in deps:
        parts.append(f"{_SEPARATOR}\nMSG: {dep_name}\n{fields.strip()}\n")
    return "".join(parts)


_TIME = ("builtin_interfaces/Time", "int32 sec\nuint32 nanosec")
_DIMENSION = ("std_msgs/MultiArrayDimension", "string label\nuint32 size\nuint32 stride")
_LAYOUT = ("std_msgs/MultiArrayLayout", "MultiArrayDimension[] dim\nuint32 data_offset")

#: Types the engine, references, controller diagnostics and /clock use.
KNOWN_TYPES: dict[str, MessageType] = {
    t.name: t
    for t in (
        MessageType(
            "std_msgs/msg/Float64",
            _definition("float64 data"),
            "RIHS01_705ba9c3d1a09df43737eb67095534de36fd426c0587779bda2bc51fe790182a",
        ),
        MessageType(
            "std_msgs/msg/Float64MultiArray",
            _definition("MultiArrayLayout layout\nfloat64[] data", _LAYOUT, _DIMENSION),
            "RIHS01_1025ddc6b9552d191f89ef1a8d2f60f3d373e28b283d8891ddcc974e8c55397f",
        ),
        MessageType(
            "std_msgs/msg/Int64",
            _definition("int64 data"),
            "RIHS01_8cd1048c2f186b6bd9a92472dc1ce51723c0833a221e2b7aecfff111774f4b49",
        ),
        MessageType(
            "std_msgs/msg/String",
            _definition("string data"),
            "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18",
        ),
        MessageType(
            "rosgraph_msgs/msg/Clock",
            _definition("builtin_interfaces/Time clock", _TIME),
            "RIHS01_692f7a66e93a3c83e71765d033b60349ba68023a8c689a79e48078bcb5c58564",
        ),
    )
}


def message_type(name: str) -> MessageType:
    """The :class:`MessageType` for ``pkg/msg/Type``: the table above, else the ROS share dirs.

    Raises :class:`WriterError` when the type is nowhere to be found, since a bag without
    a schema could not be read back.
    """
    known = KNOWN_TYPES.get(name)
    if known is not None:
        return known
    found = _from_share(name)
    if found is None:
        raise WriterError(
            f"unknown message type {name!r}: not among {sorted(KNOWN_TYPES)} and no "
            f"share/<pkg>/msg/<Type>.json under AMENT_PREFIX_PATH"
        )
    return found


def _from_share(name: str) -> MessageType | None:
    """Build a type from an installed package's .msg and .json files (ROS 2 Iron or later)."""
    parts = name.split("/")
    if len(parts) != 3 or parts[1] != "msg":
        return None
    for prefix in filter(None, os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)):
        base = Path(prefix, "share", parts[0], "msg", parts[2])
        try:
            description = json.loads(base.with_suffix(".json").read_text())
            main = base.with_suffix(".msg").read_text()
            hashes = {h["type_name"]: h["hash_string"] for h in description["type_hashes"]}
            deps = []
            for ref in description["type_description_msg"]["referenced_type_descriptions"]:
                pkg, _, typ = ref["type_name"].split("/")
                text = Path(prefix, "share", pkg, "msg", typ + ".msg").read_text()
                deps.append((f"{pkg}/{typ}", text))
            return MessageType(name, _definition(main, *deps), hashes[name])
        except (OSError, ValueError, KeyError, TypeError):
            continue
    return None
