"""The side-scan subpackage's exception."""

from auvpost.errors import AuvpostError


class SidescanError(AuvpostError):
    """The side-scan products cannot be made from the given data or options."""
