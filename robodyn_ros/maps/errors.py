"""Errors of the map-file loader."""

__all__ = ['MapFileError']


class MapFileError(ValueError):
    """A map file or its image that cannot be used; the message is one line naming it."""
