"""Record an identification run: engine, excitation and recorder, one process each.

    ros2 launch diesel_ros record.launch.py bag:=runs/ident duration:=1500 noise:=true
    ros2 launch diesel_ros record.launch.py --show-args

In lockstep (the default) the engine steps as fast as the recorder acknowledges samples,
so the bag holds every sample; it stops stepping after ``duration`` s of engine time and
logs so: end the launch with Ctrl-C then, and the recorder closes the bag. The same run
in one process is ``diesel-ros record``.
"""

from diesel_ros.system.launch_files import launch_description
from diesel_ros.system.launching import RECORD_ARGUMENTS, record_parameters


def generate_launch_description() -> object:
    """The arguments of RECORD_ARGUMENTS and the nodes that record_parameters gives."""
    return launch_description(RECORD_ARGUMENTS, record_parameters)
