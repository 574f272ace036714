"""Errors the user can cause: bad input files, bad configuration, unreachable links.

Every reader and validator raises one of these with a message naming the file and the
place (record, line, sample index), so the CLI prints one line and exits with code 2.
"""
from __future__ import annotations

__all__ = ["ThermaltrackError", "ConfigurationError", "InputError", "LinkError"]


class ThermaltrackError(ValueError):
    """Base class of user-facing errors (a ``ValueError`` so plain callers can catch it)."""


class ConfigurationError(ThermaltrackError):
    """A preset, parameter set or experiment configuration that cannot be right."""


class InputError(ThermaltrackError):
    """Bad input data: a file, a record or a sample that cannot be used.

    ``source`` names the file (or stream) and ``where`` the record or sample.
    """

    def __init__(self, message: str, *, source: str | None = None, where: str | None = None):
        self.source = source
        self.where = where
        prefix = ""
        if source:
            prefix = f"{source}"
            if where:
                prefix += f" ({where})"
            prefix += ": "
        super().__init__(prefix + message)


class LinkError(ThermaltrackError):
    """A live link that cannot be opened, or went silent."""
