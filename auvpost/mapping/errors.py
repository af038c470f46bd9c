"""The mapping subpackage's exception."""

from auvpost.errors import AuvpostError


class MappingError(AuvpostError):
    """The map cannot be built from the given data or options."""
