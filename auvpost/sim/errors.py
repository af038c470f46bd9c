"""The simulator's exception."""

from auvpost.errors import AuvpostError


class SimulationError(AuvpostError):
    """The simulator cannot build the requested dive."""
