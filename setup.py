"""Build script for diesel_ros, for both colcon (ament_python) and plain pip.

``ros2 run diesel_ros NAME`` runs ``<prefix>/lib/diesel_ros/NAME``. colcon puts the console
scripts there itself (setup.cfg). A pip wheel puts them in ``<prefix>/bin`` and ignores
setup.cfg, so for wheel builds only we also ship small shims in ``lib/diesel_ros/`` (as
data files) that exec ``<prefix>/bin/NAME``. Colcon never builds a wheel, so the shims never
clash with its scripts.
"""

import sys
from glob import glob
from pathlib import Path

from setuptools import find_packages, setup

PACKAGE = "diesel_ros"
EXECUTABLES = {
    "engine": "diesel_ros.nodes.engine:main",
    "excitation": "diesel_ros.nodes.excitation:main",
    "reference": "diesel_ros.nodes.reference:main",
    "controller": "diesel_ros.nodes.controller:main",
    "baseline": "diesel_ros.nodes.baseline:main",
    "nmpc": "diesel_ros.nodes.nmpc:main",
    "recorder": "diesel_ros.nodes.recorder:main",
    "player": "diesel_ros.nodes.player:main",
}

data_files = [
    ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
    (f"share/{PACKAGE}", ["package.xml"]),
    (f"share/{PACKAGE}/config", sorted(glob("config/*.yaml"))),
    (f"share/{PACKAGE}/config/profiles", sorted(glob("config/profiles/*.yaml"))),
    (f"share/{PACKAGE}/launch", sorted(glob("launch/*.launch.py"))),
    # the default identified model (make model), used when no model is given
    (f"share/{PACKAGE}/models/default", sorted(glob("models/default/*"))),
]
if any(cmd in sys.argv for cmd in ("bdist_wheel", "editable_wheel")):
    shims = sorted(str(p) for p in Path("resource/shims").glob("*"))
    data_files.append((f"lib/{PACKAGE}", shims))

# Compatible ranges; requirements.lock pins the exact versions `make` installs. package.xml
# names the same dependencies by their rosdep keys (test/test_dependencies.py keeps the two
# lists in step).
INSTALL_REQUIRES = [
    "numpy>=1.26,<3",
    "scipy>=1.11,<2",
    "threadpoolctl>=3.1,<4",
    # live progress bars on a terminal (diesel_ros.progress)
    "tqdm>=4.60,<5",
    "numba>=0.59",
    "matplotlib>=3.7,<4",
    "PyYAML>=6.0,<7",
    "safetensors>=0.4,<1",
    "mcap>=1.1,<2",
    "mcap-ros2-support>=0.5,<1",
    "rosbags>=0.10,<1",
    "zstandard>=0.22",
    "lz4>=4.0,<5",
    # the NMPC controller (IPOPT ships inside the wheel)
    "casadi>=3.8,<3.9",
]

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    data_files=data_files,
    install_requires=INSTALL_REQUIRES,
    extras_require={
        # The ROS 2 (Kilted) wheels from PyPI, for a venv without a ROS 2 install; on a
        # ROS 2 install rclpy and the messages come from ROS (package.xml, rosdep).
        "ros": [
            "ros-rclpy>=9.1,<10",
            "ros-std-msgs>=5.5,<6",
            "ros-rosgraph-msgs>=2.3,<3",
            "ros-rmw-fastrtps-cpp>=9.3,<10",
            "ros-ament-index-python>=1.11,<2",
        ],
        "test": ["pytest>=8", "pytest-timeout>=2.3", "hypothesis>=6.100"],
        # diesel-ros fit --kind deep|auto (the SUBNET model); imported only there.
        "deep": ["torch>=2.2"],
        # diesel-ros compare --scheduler: fan the runs out to a Dask cluster; imported only
        # there (diesel_ros.system.cluster says which extra is missing).
        "cluster": ["dask>=2026.1", "distributed>=2026.1"],
    },
    zip_safe=True,
    maintainer="diesel_ros developers",
    maintainer_email="diesel-ros@example.invalid",
    description="Neural modelling and control of a Diesel engine with pollution constraints",
    license="Apache-2.0",
    python_requires=">=3.11",
    entry_points={
        "console_scripts": [f"{name} = {target}" for name, target in EXECUTABLES.items()]
        + ["diesel-ros = diesel_ros.cli:main"],
        # the fixtures users test their nodes with (docs/ROS.md): an in-process engine
        "pytest11": ["diesel_ros.testing = diesel_ros.testing"],
    },
)
