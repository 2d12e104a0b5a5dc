"""Where the installed package keeps its data: config, launch files, the default model.

``ros2 launch`` and ``diesel-ros loop`` find the default model in the same place, the
package's share directory: ``<prefix>/share/diesel_ros`` after ``pip install`` or
``colcon build`` alike (the ament index when it knows the package, else this Python's
prefix).
"""

from __future__ import annotations

import sys
from pathlib import Path

__all__ = ["PACKAGE", "default_model", "share_directory"]

PACKAGE = "diesel_ros"


def share_directory() -> Path:
    """The package's share directory; FileNotFoundError if the package is not installed."""
    try:
        from ament_index_python.packages import (
            PackageNotFoundError,
            get_package_share_directory,
        )
    except ImportError:  # a plain Python install without the ament index
        pass
    else:
        try:
            return Path(get_package_share_directory(PACKAGE))
        except (PackageNotFoundError, LookupError, ValueError, OSError):
            pass  # not in the index, or no AMENT_PREFIX_PATH at all: try this prefix
    candidate = Path(sys.prefix) / "share" / PACKAGE
    if (candidate / "package.xml").is_file():
        return candidate
    raise FileNotFoundError(
        f"the {PACKAGE} share directory is not installed (looked in the ament index and "
        f"{candidate}); install the package with pip or colcon")


def default_model() -> Path:
    """The identified model shipped in the package (``make model`` regenerates it)."""
    return share_directory() / "models" / "default"
