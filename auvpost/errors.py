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


def read_yaml(path, *, what: str, error: type[AuvpostError], hint: str = "") -> object:
    """The YAML document of a user's file, or `error` naming the file as `what` (unreadable, or invalid YAML)."""
    import yaml

    try:
        return yaml.safe_load(path.read_text())
    except OSError as err:
        raise error(f"cannot read {what} {path}: {err.strerror}", hint=hint) from None
    except yaml.YAMLError as err:
        raise error(f"{what} {path} is not valid YAML: {str(err).splitlines()[0]}", hint=hint) from None
