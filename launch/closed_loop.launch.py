"""The closed loop on a ROS 2 install: engine, reference, controller and recorder.

    ros2 launch diesel_ros closed_loop.launch.py model:=runs/demo/model bag:=runs/loop_bag

Each node reads its parameters from config/<node>.yaml of this package; ``model`` is the
identified model the controller learns through (and the engine runs, with plant:=neural).
Without ``ros2 launch``, ``diesel-ros loop`` runs the same set in one process.
"""

from pathlib import Path

from ament_index_python.packages import get_package_share_directory
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from launch import LaunchDescription


def generate_launch_description() -> LaunchDescription:
    config = Path(get_package_share_directory("diesel_ros")) / "config"
    model = LaunchConfiguration("model")
    plant = LaunchConfiguration("plant")
    bag = LaunchConfiguration("bag")
    eta_op = LaunchConfiguration("eta_op")

    def node(name: str, **params: object) -> Node:
        return Node(package="diesel_ros", executable=name, name=name, output="screen",
                    parameters=[str(config / f"{name}.yaml"), params])

    return LaunchDescription([
        DeclareLaunchArgument("model", description="identified model directory"),
        DeclareLaunchArgument("plant", default_value="physics", description="physics|neural"),
        DeclareLaunchArgument("bag", default_value="closed_loop_bag"),
        DeclareLaunchArgument("eta_op", default_value="0.2"),
        node("engine", plant=plant, model=model),
        node("reference"),
        node("controller", model=model, eta_op=eta_op),
        node("recorder", output=bag),
    ])
