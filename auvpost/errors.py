"""The root of auvpost's exceptions; each subpackage derives its own, and the CLI turns them into one line."""


class AuvpostError(Exception):
    """A problem with the user's input or environment, reported as one line plus a hint of what to do."""

    def __init__(self, message: str, *, hint: str = "") -> None:
        super().__init__(message)
        self.hint = hint

    def one_line(self) -> str:
        text = str(self)
        return f"{text} — {self.hint}" if self.hint else text


class ConfigError(AuvpostError):
    """An invalid configuration file or option."""
