"""A dive's truth folder (truth/, written by `auvpost simulate`): data like any input, read and checked here.

trajectory.csv: t, x, y, z, qx, qy, qz, qw (s; m; base_link → map, ENU); objects.json: the true object poses and
boxes (docs/workspace.md). Only scoring reads them, never an algorithm's loop.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from auvpost.geometry import transform_matrix
from auvpost.io.errors import IngestError
from auvpost.io.nav import NavTrack

TRUTH_FILES = ("trajectory.csv", "objects.json")
_HINT = "give the dive's truth/ folder as `auvpost simulate` writes it (trajectory.csv, objects.json)"


def check_truth_folder(folder: Path) -> Path:
    """The folder, or one IngestError naming what is missing."""
    folder = Path(folder)
    if not folder.is_dir():
        raise IngestError(f"truth folder {folder} does not exist", hint=_HINT)
    for name in TRUTH_FILES:
        if not (folder / name).is_file():
            raise IngestError(f"truth folder {folder} has no {name}", hint=_HINT)
    return folder


def load_trajectory(path: Path) -> NavTrack:
    """truth/trajectory.csv as an interpolable track."""
    try:
        rows = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    except (OSError, ValueError) as err:
        raise IngestError(f"cannot read true trajectory {path}: {str(err).splitlines()[0]}", hint=_HINT) from None
    if rows.shape[1] != 8 or len(rows) < 2 or not np.all(np.isfinite(rows)):
        raise IngestError(f"true trajectory {path} needs rows of 8 finite numbers (t, x, y, z, qx, qy, qz, qw)", hint=_HINT)
    return NavTrack(rows[:, 0], rows[:, 1:4], rows[:, 4:8], np.full((len(rows), 6, 6), np.nan), max_gap=0.5)


def load_true_objects(path: Path) -> list[dict]:
    """The objects of truth/objects.json, each with id, position, orientation, bbox_min and bbox_max checked."""
    try:
        objects = json.loads(Path(path).read_text())["objects"]
        for o in objects:
            for key, n in (("position", 3), ("orientation", 4), ("bbox_min", 3), ("bbox_max", 3)):
                if np.asarray(o[key], float).shape != (n,):
                    raise ValueError(f"{key} of object {o.get('id')} is not {n} numbers")
            if "id" not in o:
                raise KeyError("id")
    except OSError as err:
        raise IngestError(f"cannot read true objects {path}: {err.strerror}", hint=_HINT) from None
    except (ValueError, KeyError, TypeError) as err:
        raise IngestError(f"true objects {path} are malformed: {err}", hint=_HINT) from None
    return objects


def true_object_poses(path: Path) -> dict[str, np.ndarray]:
    """Object id → 4 × 4 world ← object of truth/objects.json."""
    return {o["id"]: transform_matrix(np.asarray(o["position"], float), np.asarray(o["orientation"], float))
            for o in load_true_objects(path)}


def true_objects_box(truth: Path, margin: float) -> tuple[np.ndarray, np.ndarray] | None:
    """The box around the true objects (truth/objects.json), grown by margin: a model of the objects is measured
    there, the seabed around them included; None without them."""
    path = Path(truth) / "objects.json"
    objs = load_true_objects(path) if path.exists() else []
    if not objs:
        return None
    return (np.min([o["bbox_min"] for o in objs], axis=0) - margin, np.max([o["bbox_max"] for o in objs], axis=0) + margin)
