"""Thin ROS 2 nodes over the ROS-free core: parameters, topics, timers, logging.

One node per file, named after its executable (``ros2 run diesel_ros NAME``); the
shared wiring (ranged parameters, QoS, main()) is in ``_common``, and ``session`` runs
several nodes in one process for the ``diesel-ros`` commands and the tests.
"""
