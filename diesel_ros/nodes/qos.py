"""The QoS every diesel_ros topic uses, /clock included.

Reliable, so a lockstep loop never loses a sample, and keep-last 100, so a subscriber that
falls behind for a moment (the recorder writing a chunk) absorbs the burst. A subscriber in
another process (your own node, ``ros2 topic echo``) should ask for reliable delivery too;
with best effort it may miss samples whenever it is slower than the engine.
"""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

__all__ = ["SAMPLE_QOS"]

#: QoS of every per-sample topic and of /clock.
SAMPLE_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
