"""Progress bars for long steps: rich on a terminal, silent in CI, under --quiet, or when output is piped.

Bars nest: a bar opened while another is shown becomes a further line of the same display (the runner's dives
and stages, and inside them a step's own bar), since a terminal holds one live display at a time.
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Callable, Iterator

from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

_quiet = False
_active: Progress | None = None


def set_quiet(quiet: bool) -> None:
    global _quiet
    _quiet = quiet


def enabled() -> bool:
    return not _quiet and not os.environ.get("CI") and sys.stderr.isatty()


@contextlib.contextmanager
def progress(description: str, total: float | None = None) -> Iterator[Callable[[float], None]]:
    """Yield advance(n); shows a bar only where one is wanted."""
    global _active
    if not enabled():
        yield lambda n=1: None
        return
    if _active is not None:  # nested: one more line of the display that is shown
        bar = _active
        task = bar.add_task(description, total=total)
        try:
            yield lambda n=1: bar.advance(task, n)
        finally:
            bar.remove_task(task)
        return
    columns = [TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn()]
    with Progress(*columns, transient=True) as bar:
        _active = bar
        task = bar.add_task(description, total=total)
        try:
            yield lambda n=1: bar.advance(task, n)
        finally:
            _active = None
