"""auvpost's own voxel map file (map/voxels.npz), documented in docs/workspace.md."""

from __future__ import annotations

import zipfile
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
    keys, lo = vm.blocks()
    m = vm.model
    arrays = {"format": np.array(FORMAT), "resolution": np.array(vm.resolution), "frame": np.array(frame),
              "origin": np.zeros(3), "block_size": np.array(BLOCK), "block_keys": keys, "logodds": lo,
              "sensor_model": np.array([m.hit, m.miss, m.lo, m.hi])}
    with atomic_path(path) as tmp, zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zf:
        for name, arr in arrays.items():  # np.savez, but with fixed entry dates: the same map gives the same bytes
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            info._compresslevel = 1  # deflate's fastest (4x its default, a file 1.8x larger); public from Python 3.13
            with zf.open(info, "w") as fh:
                np.lib.format.write_array(fh, np.asanyarray(arr), allow_pickle=False)


def load_map(path: Path) -> tuple[VoxelMap, str]:
    """(map, frame) from a voxels.npz file."""
    try:
        with np.load(path) as z:
            if str(z["format"]) != FORMAT:
                raise MappingError(f"{path} is not an auvpost voxel map ({z['format']})")
            hit, miss, lo_, hi = z["sensor_model"]
            vm = VoxelMap.from_blocks(float(z["resolution"]), SensorModel(hit, miss, lo_, hi), z["block_keys"],
                                      z["logodds"])
            return vm, str(z["frame"])
    except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile) as err:
        raise MappingError(f"cannot read voxel map {path}: {err}", hint="rebuild it with `auvpost map --force`") from None
