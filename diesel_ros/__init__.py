"""diesel_ros: neural modelling and control of a turbocharged Diesel engine on ROS 2.

Implements Ouladsine, Bloch and Dovifaaz, "Neural Modelling and Control of a Diesel
Engine with Pollution Constraints". The subpackages follow the paper's sections:
``engine`` (the plant), ``identification`` (section 2), ``control`` (section 3),
``signals`` (excitation and reference profiles), ``bag`` (recording and reading),
``nodes`` (thin ROS 2 wrappers) and ``cli`` (the ``diesel-ros`` command).
Everything but ``nodes`` and ``cli`` is ROS-free.
"""

__version__ = "0.1.0"
