"""The installed share directory, as the system layer and its callers have always named it.

The lookup itself lives in the ROS-free core (:mod:`diesel_ros.share`), so that the nodes
(the controllers' default model) and the reference profiles use the very same one.
"""

from __future__ import annotations

from diesel_ros.share import PACKAGE, default_model, default_profile, share_directory

__all__ = ["PACKAGE", "default_model", "default_profile", "share_directory"]
