"""Offered QoS profiles in rosbag2's metadata format (version 9).

rosbag2 stores, per topic, the QoS its publishers offered: as a YAML string in the MCAP
channel metadata (``offered_qos_profiles``) and as a YAML list in metadata.yaml. Version
9 writes policies by lower-case name and durations as ``{sec, nsec}``, with rmw's
"infinite" as 9223372036 s 854775807 ns. ``ros2 bag play`` re-offers these profiles, so
they have to be right for the bag to replay with the same reliability.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import yaml

#: rmw's infinite duration, the default of deadline, lifespan and liveliness lease.
INFINITE_NS = 2**63 - 1


@dataclass(frozen=True)
class Qos:
    """One offered QoS profile; policy names as rosbag2 writes them (``keep_last``...)."""

    history: str = "keep_last"
    depth: int = 100
    reliability: str = "reliable"
    durability: str = "volatile"
    liveliness: str = "automatic"
    deadline_ns: int = INFINITE_NS
    lifespan_ns: int = INFINITE_NS
    liveliness_lease_duration_ns: int = INFINITE_NS
    avoid_ros_namespace_conventions: bool = False

    def as_dict(self) -> dict[str, object]:
        """The profile as one entry of rosbag2's ``offered_qos_profiles`` list."""
        return {
            "history": self.history,
            "depth": self.depth,
            "reliability": self.reliability,
            "durability": self.durability,
            "deadline": _duration(self.deadline_ns),
            "lifespan": _duration(self.lifespan_ns),
            "liveliness": self.liveliness,
            "liveliness_lease_duration": _duration(self.liveliness_lease_duration_ns),
            "avoid_ros_namespace_conventions": self.avoid_ros_namespace_conventions,
        }


def _duration(ns: int) -> dict[str, int]:
    sec, nsec = divmod(min(int(ns), INFINITE_NS), 1_000_000_000)
    return {"sec": sec, "nsec": nsec}


def qos_yaml(profiles: Sequence[Qos]) -> str:
    """Serialize profiles as the YAML string of the MCAP channel metadata."""
    if not profiles:
        return ""
    return yaml.safe_dump([p.as_dict() for p in profiles], sort_keys=False).rstrip("\n")


def parse_qos_yaml(text: str) -> list[dict[str, object]]:
    """The list form of a channel's ``offered_qos_profiles`` string, for metadata.yaml."""
    if not text.strip():
        return []
    loaded = yaml.safe_load(text)
    if not isinstance(loaded, list):
        raise ValueError("offered_qos_profiles is not a YAML list")
    return loaded


#: What every diesel_ros sample topic offers (SAMPLE_QOS in nodes/qos.py).
SAMPLE_QOS_YAML = qos_yaml([Qos()])
