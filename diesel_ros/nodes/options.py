"""The option sets of the nodes' string parameters, one :class:`~enum.StrEnum` each.

A node declares such a parameter with :func:`~diesel_ros.nodes.parameters.declare_choice`,
so ROS users see the allowed values in the descriptor and a wrong one is refused by name;
the loop description and the launch arguments take the same enums, so all of them agree
on what is allowed. A member is its string (``EngineMode.LOCKSTEP == "lockstep"``), so YAML
files, ``-p mode:=lockstep`` and the command line keep their plain words.
"""

from __future__ import annotations

from enum import StrEnum

__all__ = ["Compression", "EngineMode", "ExcitationSignal", "ExecutorKind", "LogStamp",
           "OpacityPenalty", "PlantKind", "ReplayMode"]


class EngineMode(StrEnum):
    """How the engine advances: one sample per command, or one per Ts of wall time."""

    LOCKSTEP = "lockstep"
    REALTIME = "realtime"


class PlantKind(StrEnum):
    """What is behind the engine's topics."""

    PHYSICS = "physics"  #: the virtual engine (mean-value model)
    NEURAL = "neural"  #: the identified model (paper section 3.2)


class ExecutorKind(StrEnum):
    """The executor an executable spins on (``executor`` parameter)."""

    SINGLE = "single"  #: rclpy's SingleThreadedExecutor
    EVENTS = "events"  #: rclpy's EventsExecutor: faster, but no publication stamps


class ReplayMode(StrEnum):
    """How the player paces a bag."""

    TIMED = "timed"  #: the recorded timing divided by ``rate``
    FAST = "fast"  #: one sample per executor turn
    LOCKSTEP = "lockstep"  #: the next sample once the pace topic answered (lossless)


class ExcitationSignal(StrEnum):
    """The excitation node's signal (:mod:`diesel_ros.signals.excitation`)."""

    APRBS = "aprbs"
    PRBS = "prbs"
    STEPS = "steps"
    CHIRP = "chirp"


class OpacityPenalty(StrEnum):
    """The opacity term of criterion (22) in the neural controller (``opacity_penalty``)."""

    TWO_SIDED = "two_sided"  #: the paper's e_z = Op_ref - Op_hat
    EXCESS = "excess"  #: only opacity above Op_ref is penalised


class Compression(StrEnum):
    """Chunk compression of the recorder's bag writer."""

    ZSTD = "zstd"
    LZ4 = "lz4"
    NONE = "none"


class LogStamp(StrEnum):
    """Where the recorder takes a message's log time from."""

    PUBLICATION = "publication"  #: the publisher's source time (needed for the ack)
    RECEPTION = "reception"  #: when the recorder received it
