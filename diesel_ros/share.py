"""Where the installed package keeps its data: config, profiles, launch files, the model.

One lookup for every layer: the ``reference`` node's default profile
(``config/profiles/fig11.yaml``), the controllers' default model (``models/default``),
``ros2 launch`` and the commands all read the package's share directory,
``<prefix>/share/diesel_ros`` after ``pip install`` or ``colcon build`` alike.

It is found without importing ROS (this module is in the ROS-free core), by the rule
``ament_index_python`` applies: the first prefix of ``AMENT_PREFIX_PATH`` whose ament
index registers the package; then the prefix this package is installed under, and this
Python's prefix; last, a source checkout, whose root has the same layout (package.xml,
config/, launch/, models/).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

__all__ = ["PACKAGE", "default_model", "default_profile", "share_directory"]

PACKAGE = "diesel_ros"

_HERE = Path(__file__).resolve().parent  # .../diesel_ros


def _candidates() -> list[Path]:
    found = []
    for entry in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        marker = Path(entry) / "share" / "ament_index" / "resource_index" / "packages"
        if entry and (marker / PACKAGE).is_file():
            found.append(Path(entry) / "share" / PACKAGE)
    # <prefix>/lib/pythonX.Y/site-packages/diesel_ros: the prefix is four levels up
    installed = _HERE.parents[3] if len(_HERE.parents) > 3 else None
    for prefix in (installed, Path(sys.prefix)):
        if prefix is not None:
            found.append(prefix / "share" / PACKAGE)
    found.append(_HERE.parent)  # a source checkout (or a colcon --symlink-install)
    return found


def share_directory() -> Path:
    """The package's share directory; FileNotFoundError if the package is not installed."""
    candidates = _candidates()
    for candidate in candidates:
        if (candidate / "package.xml").is_file():
            return candidate
    looked = ", ".join(str(c) for c in dict.fromkeys(candidates))
    raise FileNotFoundError(
        f"the {PACKAGE} share directory is not installed (looked in {looked}); install the "
        "package with pip or colcon")


def default_model() -> Path:
    """The identified model shipped in the package (``make model`` regenerates it)."""
    return share_directory() / "models" / "default"


def default_profile() -> Path:
    """The default reference profile: the accelerations of the paper's Figure 11."""
    return share_directory() / "config" / "profiles" / "fig11.yaml"
