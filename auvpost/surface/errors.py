"""The surface subpackage's exception."""

from auvpost.errors import AuvpostError


class SurfaceError(AuvpostError):
    """A range model cannot be made from this input as configured."""
