"""The root of auvpost's exceptions; each subpackage derives its own, and the CLI turns them into one line."""

import os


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


def report_bug(err: BaseException, workspace=None) -> str:
    """The one line that reports an unexpected error (a bug of auvpost's), its traceback saved by save_traceback."""
    first = str(err).splitlines()[0] if str(err) else ""
    return f"internal error: {type(err).__name__}: {first} (a bug; the traceback is in {save_traceback(err, workspace)})"


def save_traceback(err: BaseException, workspace=None) -> str:
    """Write err's traceback to WORKSPACE/error.log (or, without a writable workspace, a file in the temporary
    folder) and return the path: a bug's evidence, kept out of the user's terminal."""
    import tempfile
    import time
    import traceback
    from pathlib import Path

    text = f"{time.strftime('%Y-%m-%dT%H:%M:%SZ', time.gmtime())}\n" + "".join(traceback.format_exception(err))
    candidates = [Path(workspace) / "error.log"] if workspace else []
    candidates.append(Path(tempfile.gettempdir()) / f"auvpost-error-{os.getpid()}.log")
    for path in candidates:
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            with path.open("a") as fh:
                fh.write(text)
            return str(path)
        except OSError:
            continue
    return "nowhere (no writable folder)"


def check_options(section: object, *, positive: tuple[str, ...] = (), non_negative: tuple[str, ...] = (),
                  probability: tuple[str, ...] = ()) -> None:
    """Raise ConfigError naming the first option of a config section outside its range (None passes: unset)."""
    import math

    for names, test, what in ((positive, lambda v: v > 0, "> 0"), (non_negative, lambda v: v >= 0, "≥ 0"),
                              (probability, lambda v: 0 < v < 1, "strictly between 0 and 1")):
        for name in names:
            value = getattr(section, name)
            if value is not None and (not math.isfinite(value) or not test(value)):
                raise ConfigError(f"{name} must be {what}, got {value}")
