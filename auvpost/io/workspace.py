"""The dive workspace: one class owns its on-disk layout (docs/workspace.md), atomic writes and step markers."""

from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import os
import shutil
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from auvpost import __version__
from auvpost.io.errors import IngestError

MARKER = ".done.json"
_EDGE_BYTES = 1 << 20


def fingerprint(path: Path) -> str:
    """A cheap, stable identity of an input: size, mtime and a hash of its first and last MiB.

    Dive logs are tens of GB; hashing them whole on every rerun would cost minutes. A ROS 2 folder is
    fingerprinted over its files in name order.
    """
    path = Path(path)
    h = hashlib.sha256()
    files = sorted(p for p in path.rglob("*") if p.is_file()) if path.is_dir() else [path]
    for f in files:
        st = f.stat()
        h.update(f"{f.name}:{st.st_size}:{st.st_mtime_ns}".encode())
        with f.open("rb") as fh:
            h.update(fh.read(_EDGE_BYTES))
            if st.st_size > 2 * _EDGE_BYTES:
                fh.seek(-_EDGE_BYTES, os.SEEK_END)
                h.update(fh.read())
    return h.hexdigest()


def _jsonable(obj: object) -> object:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON serialisable: {type(obj)}")


def dumps(obj: object) -> str:
    """JSON text as every auvpost file writes it: sorted keys, 2-space indent, NumPy values as plain numbers."""
    return json.dumps(obj, indent=2, sort_keys=True, default=_jsonable, allow_nan=True) + "\n"


@contextlib.contextmanager
def atomic_path(path: Path) -> Iterator[Path]:
    """Yield a temporary sibling of path; on success it is renamed over path, on failure removed."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp) if tmp.is_dir() else tmp.unlink()


def write_text(path: Path, text: str) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(text)


def write_json(path: Path, obj: object) -> None:
    write_text(path, dumps(obj))


_DISK_ERRNOS = {errno.ENOSPC: "no space left on the device", errno.EDQUOT: "the disk quota is exceeded",
                errno.EROFS: "the file system is read-only"}


@contextlib.contextmanager
def _disk_errors(stage: Path) -> Iterator[None]:
    """A full, over-quota or read-only disk while a step writes: one IngestError naming the path (the step's
    staging folder is removed; earlier steps' outputs stay as they were)."""
    try:
        yield
    except OSError as err:
        if err.errno not in _DISK_ERRNOS:
            raise
        raise IngestError(f"cannot write {err.filename or stage}: {_DISK_ERRNOS[err.errno]}",
                          hint="free space there or give --out on another disk; finished steps are kept") from None


@dataclass(frozen=True)
class StepResult:
    """What a step run did: ran or skipped, where its outputs are, and its wall time."""

    step: str
    directory: Path
    skipped: bool
    seconds: float


class Workspace:
    """A workspace folder: ``<root>/<step>/`` per finished step, each with its resolved config and marker.

    A step is built in ``<root>/.<step>.partial/`` and renamed into place only when complete, so a crash or a
    kill leaves the previous result (or nothing), never a half one. Its marker ``.done.json`` records the
    fingerprints of its inputs and the hash of its config; a rerun with the same ones is skipped.
    """

    def __init__(self, root: Path) -> None:
        self.root = Path(root)
        if self.root.exists() and not self.root.is_dir():
            raise IngestError(f"workspace {self.root} is a file", hint="give a folder for --out")

    def step_dir(self, step: str) -> Path:
        return self.root / step

    def marker(self, step: str) -> dict | None:
        path = self.step_dir(step) / MARKER
        if not path.exists():
            return None
        try:
            return json.loads(path.read_text())
        except json.JSONDecodeError:
            return None

    @staticmethod
    def config_hash(config: Mapping) -> str:
        return hashlib.sha256(dumps(config).encode()).hexdigest()

    @staticmethod
    def fingerprints(inputs: Mapping[str, Path]) -> dict[str, str]:
        return {k: fingerprint(v) for k, v in sorted(inputs.items())}

    def is_current(self, step: str, prints: Mapping[str, str], config: Mapping) -> bool:
        marker = self.marker(step)
        return marker is not None and marker.get("config_hash") == self.config_hash(config) and marker.get("inputs") == prints

    def run_step(self, step: str, *, inputs: Mapping[str, Path], config: Mapping, build: Callable[[Path], None],
                 force: bool = False) -> StepResult:
        """Run ``build(staging_dir)`` unless the step is current; then publish the staging dir as the step."""
        final = self.step_dir(step)
        prints = self.fingerprints(inputs)
        if not force and self.is_current(step, prints, config):
            return StepResult(step, final, skipped=True, seconds=0.0)
        final.parent.mkdir(parents=True, exist_ok=True)  # a nested step (plan/survey) lives under its group
        stage = final.parent / f".{final.name}.partial"
        if stage.exists():
            shutil.rmtree(stage)
        stage.mkdir()
        t0 = time.perf_counter()
        try:
            with _disk_errors(stage):
                build(stage)
            seconds = time.perf_counter() - t0
            with _disk_errors(stage):
                (stage / "config.yaml").write_text(yaml.safe_dump(json.loads(dumps(config)), sort_keys=True))
                (stage / MARKER).write_text(dumps({
                    "step": step, "auvpost_version": __version__, "config_hash": self.config_hash(config),
                    "inputs": prints,
                    "finished_at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), "seconds": seconds,
                }))
            old = final.parent / f".{final.name}.old"
            if old.exists():
                shutil.rmtree(old)
            if final.exists():
                final.rename(old)
            stage.rename(final)
            if old.exists():
                shutil.rmtree(old)
        finally:
            if stage.exists():
                shutil.rmtree(stage)
        return StepResult(step, final, skipped=False, seconds=seconds)
