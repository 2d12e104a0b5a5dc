"""Replay a bag into the neural controller or the baseline, for offline analysis.

    ros2 launch diesel_ros replay.launch.py bag:=bags/validation out:=runs/replay
    ros2 launch diesel_ros replay.launch.py --show-args

The player publishes the bag's engine outputs and its /clock, the reference node answers
each sample, and the controller computes the command it would have sent (recorded with
``out``). The launch ends by itself when the bag has been played.
"""

from diesel_ros.system.launch_files import launch_description
from diesel_ros.system.launching import REPLAY_ARGUMENTS, replay_parameters


def generate_launch_description() -> object:
    """The arguments of REPLAY_ARGUMENTS and the nodes that replay_parameters gives."""
    return launch_description(REPLAY_ARGUMENTS, replay_parameters, shutdown_after="player")
