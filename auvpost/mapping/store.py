"""auvpost's own voxel map file (map/voxels.npz), documented in docs/workspace.md."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from auvpost.io.workspace import atomic_path
from auvpost.mapping.errors import MappingError
from auvpost.mapping.voxels import BLOCK, SensorModel, VoxelMap

FORMAT = "auvpost-voxels-1"


def save_map(path: Path, vm: VoxelMap, *, frame: str) -> None:
    """Blocks of 16³ voxels: block_keys (B, 3) int64 block indices (voxel index = key · 16 + local), logodds
    (B, 16, 16, 16) float32 indexed [x, y, z], NaN where unknown; the voxel (i, j, k) spans
    [i·res, (i+1)·res) × … in the world frame `frame` (ENU, m)."""
    keys, lo, known = vm.blocks()
    lo = np.where(known, lo, np.nan).astype(np.float32)
    m = vm.model
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, format=np.array(FORMAT), resolution=np.array(vm.resolution), frame=np.array(frame),
                                origin=np.zeros(3), block_size=np.array(BLOCK), block_keys=keys, logodds=lo,
                                sensor_model=np.array([m.hit, m.miss, m.lo, m.hi]))


def load_map(path: Path) -> tuple[VoxelMap, str]:
    """(map, frame) from a voxels.npz file."""
    try:
        with np.load(path) as z:
            if str(z["format"]) != FORMAT:
                raise MappingError(f"{path} is not an auvpost voxel map ({z['format']})")
            hit, miss, lo_, hi = z["sensor_model"]
            lo = z["logodds"]
            known = np.isfinite(lo)
            vm = VoxelMap.from_blocks(float(z["resolution"]), SensorModel(hit, miss, lo_, hi), z["block_keys"],
                                      np.nan_to_num(lo), known)
            return vm, str(z["frame"])
    except (OSError, KeyError, ValueError) as err:
        raise MappingError(f"cannot read voxel map {path}: {err}", hint="rebuild it with `auvpost map --force`") from None
