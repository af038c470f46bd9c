"""The pipeline subpackage's exception."""

from auvpost.errors import AuvpostError


class PipelineError(AuvpostError):
    """A pipeline file, a dive list or an engine that cannot be used; `problems` lists every finding."""

    def __init__(self, message: str, *, hint: str = "", problems: list[str] | None = None) -> None:
        super().__init__(message, hint=hint)
        self.problems = problems or [message]
