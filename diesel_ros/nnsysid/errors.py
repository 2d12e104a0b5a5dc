"""Exceptions of system identification: the generic engine, the Diesel pipeline, the fit.

Everything the public API raises on bad input or bad files derives from
:class:`IdentificationError`, so callers (the CLI) can catch one type and print its
message, which always says what to fix.
"""

from __future__ import annotations

from ..fileformat import FileFormatError


class IdentificationError(ValueError):
    """Bad data, bad options or a failed identification step."""


class ModelFileError(IdentificationError, FileFormatError):
    """A model directory is missing, incomplete, corrupt or from another format version.

    Also a :class:`~diesel_ros.fileformat.FileFormatError`, like the controller's file
    errors, so a caller can catch every file problem at once.
    """


class NotFittedError(IdentificationError):
    """A model was used before ``fit`` (or ``load_model``) gave it weights."""
