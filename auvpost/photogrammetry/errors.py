"""The photogrammetry subpackage's exception."""

from auvpost.errors import AuvpostError


class ReconstructionError(AuvpostError):
    """A model cannot be built from the given images or options."""
