"""Thin ROS 2 nodes over the ROS-free core: parameters, topics, timers, logging.

One node per file, named after its executable (``ros2 run diesel_ros NAME``). What they
share is public and small: :mod:`~diesel_ros.nodes.parameters` (ranged, validated
parameters), :mod:`~diesel_ros.nodes.qos` (the QoS of every topic),
:mod:`~diesel_ros.nodes.runtime` (executors, the spin loop, ``main()``) and
:mod:`~diesel_ros.nodes.gate` (input guards, once-per-sample gating). Graphs of several
nodes are assembled in :mod:`diesel_ros.system`, never here.
"""
