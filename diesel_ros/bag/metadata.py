"""rosbag2's metadata.yaml (format version 9), written and read back.

``ros2 bag info``/``play`` and ``rosbags`` open a bag directory through this file, and
``rosbags`` checks each topic's ``type_description_hash`` against the schema in the MCAP
file, so the layout follows rosbag2 exactly. diesel_ros's own facts (the sample time)
live in ``custom_data``, the map rosbag2 keeps for its users.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from .errors import CorruptBagError, TruncatedBagError
from .qos import parse_qos_yaml

METADATA_FILE = "metadata.yaml"
VERSION = 9

#: custom_data key holding the sample time Ts in integer nanoseconds.
SAMPLE_TIME_KEY = "diesel_ros.sample_time_ns"
#: custom_data key holding how many messages the recorder knows it lost.
LOST_KEY = "diesel_ros.lost_messages"
#: custom_data key: messages sent before the first /clock the recorder saw (not recorded).
UNPLACED_KEY = "diesel_ros.unplaced_messages"


@dataclass(frozen=True)
class TopicEntry:
    """One topic of a bag as metadata.yaml lists it."""

    name: str
    msgtype: str
    type_hash: str
    qos_yaml: str
    count: int


def ros_distro() -> str:
    """The distro a bag says it was written with (the wheels in the venv are Kilted)."""
    return os.environ.get("ROS_DISTRO") or "kilted"


def build_metadata(
    file_name: str,
    topics: Sequence[TopicEntry],
    start_ns: int,
    end_ns: int,
    custom_data: dict[str, str],
) -> dict[str, Any]:
    """The ``rosbag2_bagfile_information`` mapping for one MCAP file."""
    count = sum(t.count for t in topics)
    start = start_ns if count else 0
    duration = max(0, end_ns - start_ns) if count else 0
    return {
        "version": VERSION,
        "storage_identifier": "mcap",
        "duration": {"nanoseconds": duration},
        "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": count,
        "topics_with_message_count": [
            {
                "topic_metadata": {
                    "name": t.name,
                    "type": t.msgtype,
                    "serialization_format": "cdr",
                    "offered_qos_profiles": parse_qos_yaml(t.qos_yaml),
                    "type_description_hash": t.type_hash,
                },
                "message_count": t.count,
            }
            for t in topics
        ],
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": [file_name],
        "files": [
            {
                "path": file_name,
                "starting_time": {"nanoseconds_since_epoch": start},
                "duration": {"nanoseconds": duration},
                "message_count": count,
            }
        ],
        "custom_data": dict(custom_data) or None,
        "ros_distro": ros_distro(),
    }


def dump(info: dict[str, Any]) -> str:
    """The mapping as YAML text (what the MCAP ``rosbag2`` metadata record also carries)."""
    return yaml.safe_dump(info, sort_keys=False, default_flow_style=False)


def write_metadata_file(directory: Path, info: dict[str, Any]) -> None:
    """Write metadata.yaml atomically, so a crash never leaves half a file behind."""
    tmp = directory / (METADATA_FILE + ".tmp")
    tmp.write_text(dump({"rosbag2_bagfile_information": info}), encoding="utf-8")
    os.replace(tmp, directory / METADATA_FILE)


def load_metadata_file(directory: Path) -> dict[str, Any]:
    """The ``rosbag2_bagfile_information`` mapping of a bag directory, checked for shape."""
    path = directory / METADATA_FILE
    if not path.exists():
        raise TruncatedBagError(
            f"bag {directory}: no {METADATA_FILE}, so the recorder did not close it "
            f"(killed?); run `diesel-ros bag recover {directory}`"
        )
    try:
        loaded = yaml.safe_load(path.read_text(encoding="utf-8"))
        info = loaded["rosbag2_bagfile_information"]
        if not isinstance(info, dict) or not isinstance(info["relative_file_paths"], list):
            raise TypeError("unexpected layout")
        return info
    except (OSError, UnicodeDecodeError, yaml.YAMLError, KeyError, TypeError) as exc:
        raise CorruptBagError(
            f"bag {directory}: {METADATA_FILE} is unreadable ({exc}); "
            f"`diesel-ros bag recover {directory}` rewrites it from the MCAP file"
        ) from exc


def custom_data_of(info: dict[str, Any]) -> dict[str, str]:
    """The ``custom_data`` map of a metadata mapping (rosbag2 writes ``~`` when empty)."""
    data = info.get("custom_data") or {}
    return {str(k): str(v) for k, v in data.items()} if isinstance(data, dict) else {}
