"""Where the installed package keeps its files: executables, config, launch, the model.

``ros2 run``, ``ros2 launch`` and ``diesel-ros loop`` find the package the same way: its
prefix in the ament index (the ``AMENT_PREFIX_PATH`` entry holding the package marker),
which is the venv after ``pip install``, ``install/diesel_ros`` after ``colcon build``
(plain or ``--symlink-install``). When the index does not know the package (a pip install
with no ``AMENT_PREFIX_PATH``), this Python's prefix is the one pip installed into.
Executables are in ``<prefix>/lib/diesel_ros``. The data lookup itself (share directory,
default model and profile) lives in the ROS-free core (:mod:`diesel_ros.share`), so that
the nodes and the reference profiles use the very same one.
"""

from __future__ import annotations

import sys
from pathlib import Path

from diesel_ros.share import PACKAGE, default_model, default_profile, share_directory

__all__ = ["PACKAGE", "default_model", "default_profile", "executable", "package_prefix",
           "share_directory"]


def package_prefix() -> Path:
    """The install prefix of the package; FileNotFoundError if it is not installed."""
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_prefix
    except ImportError:  # a plain Python install without the ament index
        pass
    else:
        try:
            return Path(get_package_prefix(PACKAGE))
        except (PackageNotFoundError, LookupError, ValueError, OSError):
            pass  # not in the index, or no AMENT_PREFIX_PATH at all: try this prefix
    candidate = Path(sys.prefix)
    if (candidate / "share" / PACKAGE / "package.xml").is_file():
        return candidate
    raise FileNotFoundError(
        f"the {PACKAGE} package is not installed (looked in the ament index and "
        f"{candidate}); install it with pip or colcon and source the workspace")


def executable(name: str) -> Path:
    """``<prefix>/lib/diesel_ros/NAME``, what ``ros2 run diesel_ros NAME`` runs.

    FileNotFoundError naming the prefix when the install has no such executable.
    """
    prefix = package_prefix()
    exe = prefix / "lib" / PACKAGE / name
    if not exe.is_file():
        raise FileNotFoundError(
            f"no executable {name!r} in {exe.parent} (the {PACKAGE} prefix found through "
            f"the ament index); reinstall the package (make install or colcon build)")
    return exe
