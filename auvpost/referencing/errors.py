"""The referencing subpackage's exception."""

from auvpost.errors import AuvpostError


class ReferencingError(AuvpostError):
    """Referencing cannot run on the given model or data."""
