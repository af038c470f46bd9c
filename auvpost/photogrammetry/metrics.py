"""Which parts of a true surface the cameras saw: the truth samples recall is measured on (the scores themselves
are auvpost.meshes')."""

from __future__ import annotations

import numpy as np
import open3d as o3d

from auvpost.meshes import sample, sample_count
from auvpost.photogrammetry.visibility import seen_within


def visible_samples(truth: o3d.geometry.TriangleMesh, poses: list[np.ndarray], cal, max_depth: float,
                    box: tuple[np.ndarray, np.ndarray] | None) -> np.ndarray:
    """Points of the truth surface (in the box) that some image sees unoccluded within max_depth."""
    if box is not None:
        truth = truth.crop(o3d.geometry.AxisAlignedBoundingBox(*box))
    pts = sample(truth, sample_count(truth))
    return pts[seen_within(pts, truth, poses, cal, max_depth)]
