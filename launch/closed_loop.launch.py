"""The closed loop on a ROS 2 install: engine, reference, a controller and a recorder.

    ros2 launch diesel_ros closed_loop.launch.py
    ros2 launch diesel_ros closed_loop.launch.py controller:=baseline bag:=runs/loop_bag
    ros2 launch diesel_ros closed_loop.launch.py --show-args

With no argument the engine runs in real time (one sample per Ts of wall time) on the
physics plant, and the neural controller learns through the identified model that ships
with the package. Each node reads config/<node>.yaml of this package first; what the loop
decides (mode, model, d and Ts of the model, who waits for whom) comes from
``diesel_ros.system.loop.loop_parameters``, the same function ``diesel-ros loop`` uses.
"""

from pathlib import Path

from ament_index_python.packages import get_package_share_directory
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.launch_context import LaunchContext
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from launch import LaunchDescription


def generate_launch_description() -> LaunchDescription:
    """Declare the arguments; the nodes are made once their values are known."""
    from diesel_ros.system.launching import CLOSED_LOOP_ARGUMENTS

    declared = [DeclareLaunchArgument(name, default_value=default, description=text)
                for name, (default, text) in CLOSED_LOOP_ARGUMENTS.items()]
    return LaunchDescription([*declared, OpaqueFunction(function=_nodes)])


def _nodes(context: LaunchContext) -> list[Node]:
    from diesel_ros.system.launching import CLOSED_LOOP_ARGUMENTS, closed_loop_spec
    from diesel_ros.system.loop import loop_parameters

    values = {name: LaunchConfiguration(name).perform(context) for name in CLOSED_LOOP_ARGUMENTS}
    spec = closed_loop_spec(values)
    config = Path(get_package_share_directory("diesel_ros")) / "config"
    return [Node(package="diesel_ros", executable=name, name=name, output="screen",
                 parameters=[str(config / f"{name}.yaml"), params])
            for name, params in loop_parameters(spec).items()]
