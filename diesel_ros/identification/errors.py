"""Exceptions of the identification area.

Everything the public API raises on bad input or bad files derives from
:class:`IdentificationError`, so callers (the CLI) can catch one type and print its
message, which always says what to fix.
"""

from __future__ import annotations


class IdentificationError(ValueError):
    """Bad data, bad options or a failed identification step."""


class ModelFileError(IdentificationError):
    """A model directory is missing, incomplete, corrupt or from another format version."""


class NotFittedError(IdentificationError):
    """A model was used before ``fit`` (or ``load_model``) gave it weights."""
