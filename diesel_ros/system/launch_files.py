"""What the three launch files share: arguments declared from one table, nodes from one dict.

Only ``ros2 launch`` imports this module (it needs the ``launch`` and ``launch_ros``
packages of a ROS 2 install, which the PyPI wheels lack). Each launch file names its
argument table and the function of :mod:`diesel_ros.system.launching` that turns the
argument values into per-node parameters; everything else is here, once.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from diesel_ros.system.share import PACKAGE, share_directory

__all__ = ["launch_description"]

Parameters = dict[str, dict[str, object]]


def launch_description(
    arguments: dict[str, tuple[str, str]],
    parameters: Callable[[dict[str, str]], Parameters],
    *,
    shutdown_after: str | None = None,
) -> Any:
    """A LaunchDescription: the arguments, then one node per entry of ``parameters``.

    Each node reads config/<node>.yaml of the package first, then its entry, and logs to
    the screen. With ``shutdown_after``, the launch ends when that node's process does
    (the player at the end of its bag), so the others stop cleanly and the bag closes.
    """
    from launch.actions import DeclareLaunchArgument, OpaqueFunction

    from launch import LaunchDescription

    declared = [DeclareLaunchArgument(name, default_value=default, description=text)
                for name, (default, text) in arguments.items()]

    def nodes(context: Any) -> list[Any]:
        from launch.substitutions import LaunchConfiguration

        values = {name: LaunchConfiguration(name).perform(context) for name in arguments}
        return _nodes(parameters(values), shutdown_after)

    return LaunchDescription([*declared, OpaqueFunction(function=nodes)])


def _nodes(parameters: Parameters, shutdown_after: str | None) -> list[Any]:
    from launch.actions import EmitEvent, RegisterEventHandler
    from launch.event_handlers import OnProcessExit
    from launch.events import Shutdown
    from launch_ros.actions import Node

    from diesel_ros.system.launching import node_environment

    config = Path(share_directory()) / "config"
    env = node_environment(parameters)
    nodes = {name: Node(package=PACKAGE, executable=name, name=name, output="screen",
                        parameters=[str(config / f"{name}.yaml"), params],
                        additional_env=env.get(name))
             for name, params in parameters.items()}
    actions: list[Any] = list(nodes.values())
    if shutdown_after is not None:
        actions.append(RegisterEventHandler(OnProcessExit(
            target_action=nodes[shutdown_after], on_exit=[EmitEvent(event=Shutdown())])))
    return actions
