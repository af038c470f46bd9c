"""The planning subpackage's exception."""

from auvpost.errors import AuvpostError


class PlanningError(AuvpostError):
    """A plan cannot be made or checked from the given inputs."""
