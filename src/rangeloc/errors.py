"""Exceptions raised by rangeloc.

All problems caused by the user's input derive from :class:`InputError`; the
CLI prints their one-line message and exits with status 2.
"""

from __future__ import annotations


class InputError(ValueError):
    """Bad input: a one-line message naming the problem and where it is."""


class MapError(InputError):
    """A map file that cannot be read or describes invalid geometry."""
