"""Graphs of nodes: the one place where diesel_ros nodes are assembled into a system.

The nodes (:mod:`diesel_ros.nodes`) each wire one core object to topics; this package puts
several of them together: :class:`~diesel_ros.system.session.LocalSession` runs them in one
process on an isolated context, :mod:`~diesel_ros.system.loop` describes the closed loop
once (:func:`~diesel_ros.system.loop.loop_parameters`) for the commands, the multi-process
loop and the launch files, :mod:`~diesel_ros.system.record` records identification runs,
and :mod:`~diesel_ros.system.controllers` is the registry of controller kinds. The
command line and the benchmarks (:mod:`diesel_ros.benchmarks`) sit on top; nothing here
is imported by the core or the nodes.
"""
