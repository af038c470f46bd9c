"""Helpers shared by the benchmark scripts."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
SAMPLE = REPO / "sample_data" / "manifold"


def ensure_dive(path: Path, *args: str) -> Path:
    """A simulated dive at path, made with `auvpost simulate` if it is not there yet."""
    if not path.exists():
        subprocess.run([sys.executable, "-m", "auvpost.cli.main", "--quiet", "simulate", "--out", str(path), *args],
                       check=True)
    return path
