"""The io subpackage's exception: unreadable logs, missing topics, bad stamps, invalid workspaces."""

from auvpost.errors import AuvpostError


class IngestError(AuvpostError):
    """A dive log, or a file derived from it, cannot be read as auvpost needs it."""
