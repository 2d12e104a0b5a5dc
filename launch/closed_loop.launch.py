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

from diesel_ros.system.launch_files import launch_description
from diesel_ros.system.launching import CLOSED_LOOP_ARGUMENTS, closed_loop_parameters


def generate_launch_description() -> object:
    """The arguments of CLOSED_LOOP_ARGUMENTS and the nodes that closed_loop_parameters gives."""
    return launch_description(CLOSED_LOOP_ARGUMENTS, closed_loop_parameters)
