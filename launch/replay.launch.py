"""Replay a bag into the neural controller or the baseline, for offline analysis.

    ros2 launch diesel_ros replay.launch.py bag:=bags/validation out:=runs/replay
    ros2 launch diesel_ros replay.launch.py --show-args

The player publishes the bag's engine outputs and its /clock, the reference node answers
each sample, and the controller computes the command it would have sent (recorded with
``out``). The launch ends by itself when the bag has been played.
"""

from pathlib import Path

from ament_index_python.packages import get_package_share_directory
from launch.actions import DeclareLaunchArgument, EmitEvent, OpaqueFunction, RegisterEventHandler
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.launch_context import LaunchContext
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from launch import LaunchDescription


def generate_launch_description() -> LaunchDescription:
    """Declare the arguments; the nodes are made once their values are known."""
    from diesel_ros.system.launching import REPLAY_ARGUMENTS

    declared = [DeclareLaunchArgument(name, default_value=default, description=text)
                for name, (default, text) in REPLAY_ARGUMENTS.items()]
    return LaunchDescription([*declared, OpaqueFunction(function=_nodes)])


def _nodes(context: LaunchContext) -> list[object]:
    from diesel_ros.system.launching import REPLAY_ARGUMENTS, replay_parameters

    values = {name: LaunchConfiguration(name).perform(context) for name in REPLAY_ARGUMENTS}
    config = Path(get_package_share_directory("diesel_ros")) / "config"
    nodes = {name: Node(package="diesel_ros", executable=name, name=name, output="screen",
                        parameters=[str(config / f"{name}.yaml"), params])
             for name, params in replay_parameters(values).items()}
    # The player ends when the bag is done: then stop the rest (the recorder closes its bag).
    done = RegisterEventHandler(OnProcessExit(target_action=nodes["player"],
                                              on_exit=[EmitEvent(event=Shutdown())]))
    return [*nodes.values(), done]
