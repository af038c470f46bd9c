"""The environment `make` builds holds exactly the locked versions (requirements.lock), nothing more or less."""

from __future__ import annotations

import re
import subprocess
import sys

from tests.conftest import REPO


def _pins(lines) -> dict[str, str]:
    """{canonical name: version} of `name==version` lines (PEP 503 names: case and -_. folded)."""
    pins = {}
    for line in lines:
        line = line.split("#")[0].strip()
        if line and not line.startswith("-e "):
            name, version = line.split("==")
            pins[re.sub(r"[-_.]+", "-", name).lower()] = version
    return pins


def test_installed_versions_are_the_locked_ones():
    freeze = subprocess.run([sys.executable, "-m", "pip", "freeze", "--all", "--exclude-editable"],
                            capture_output=True, text=True)
    assert freeze.returncode == 0, freeze.stderr
    installed = _pins(freeze.stdout.splitlines())
    locked = _pins((REPO / "requirements.lock").read_text().splitlines())
    assert installed == locked, {name: (installed.get(name), locked.get(name))
                                 for name in installed.keys() | locked.keys() if installed.get(name) != locked.get(name)}
