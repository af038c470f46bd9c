"""The committed sample dive is exactly what its documented command regenerates (and so: deterministic)."""

from __future__ import annotations

import filecmp
import shlex

from tests.conftest import REPO, SAMPLE
from tests.helpers import run_cli


def _documented_command() -> list[str]:
    lines = [line.strip() for line in (REPO / "sample_data" / "README.md").read_text().splitlines()]
    (cmd,) = [line for line in lines if line.startswith(".venv/bin/auvpost simulate")]
    return shlex.split(cmd)[1:]


def test_sample_regenerates_identically(tmp_path):
    args = _documented_command()
    out = tmp_path / "manifold"
    args[args.index("--out") + 1] = str(out)
    result = run_cli(*args)
    assert result.exit_code == 0, result.stderr
    files = sorted(p.relative_to(SAMPLE) for p in SAMPLE.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(out) for p in out.rglob("*") if p.is_file())
    for rel in files:
        assert filecmp.cmp(SAMPLE / rel, out / rel, shallow=False), rel


def test_sample_data_is_small():
    total = sum(p.stat().st_size for p in (REPO / "sample_data").rglob("*") if p.is_file())
    assert total <= 25 * 2**20
