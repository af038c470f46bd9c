"""The report subpackage's exception."""

from auvpost.errors import AuvpostError


class ReportError(AuvpostError):
    """There is nothing to report, or a workspace is not readable."""
