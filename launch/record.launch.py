"""Record an identification run: engine, excitation and recorder, one process each.

    ros2 launch diesel_ros record.launch.py bag:=runs/ident duration:=1500 noise:=true
    ros2 launch diesel_ros record.launch.py --show-args

In lockstep (the default) the engine steps as fast as the recorder acknowledges samples,
so the bag holds every sample; it stops stepping after ``duration`` s of engine time and
logs so: end the launch with Ctrl-C then, and the recorder closes the bag. The same run
in one process is ``diesel-ros record``.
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
    from diesel_ros.system.launching import RECORD_ARGUMENTS

    declared = [DeclareLaunchArgument(name, default_value=default, description=text)
                for name, (default, text) in RECORD_ARGUMENTS.items()]
    return LaunchDescription([*declared, OpaqueFunction(function=_nodes)])


def _nodes(context: LaunchContext) -> list[Node]:
    from diesel_ros.system.launching import RECORD_ARGUMENTS, record_parameters

    values = {name: LaunchConfiguration(name).perform(context) for name in RECORD_ARGUMENTS}
    config = Path(get_package_share_directory("diesel_ros")) / "config"
    return [Node(package="diesel_ros", executable=name, name=name, output="screen",
                 parameters=[str(config / f"{name}.yaml"), params])
            for name, params in record_parameters(values).items()]
