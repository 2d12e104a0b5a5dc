"""Errors of the control area: one base class, so a node can catch everything it owns.

Every error raised on purpose by :mod:`diesel_ros.control` derives from
:class:`ControlError`; the messages say what to fix (which file, which signal, which
parameter). Nothing internal (numpy, safetensors, json) leaks past the public API.
"""

from __future__ import annotations

from ..fileformat import FileFormatError


class ControlError(Exception):
    """Base of every error the ``diesel_ros.control`` area raises on purpose."""


class ControlConfigError(ControlError, ValueError):
    """A controller or learning parameter is missing, of the wrong type or out of range."""


class ControlInputError(ControlError, ValueError):
    """A measurement or reference handed to a controller is not finite.

    Raised before any state changes, so the node can count the sample and go on.
    """


class ModelInterfaceError(ControlError, TypeError):
    """The direct model does not offer what the controller needs (sub-model, input)."""


class ControllerFileError(ControlError, FileFormatError):
    """Base of the errors on saving or loading a controller.

    Also a :class:`~diesel_ros.fileformat.FileFormatError`, like the model file errors.
    """


class ControllerFileNotFoundError(ControllerFileError, FileNotFoundError):
    """The controller directory or one of its two files is missing."""


class CorruptControllerFileError(ControllerFileError, ValueError):
    """A controller file exists but cannot be read back (bad JSON, bad tensors, shapes)."""
