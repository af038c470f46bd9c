"""One sensor checks the other: the photogrammetric model of the same dive registered onto the range model (ICP,
the navigation both were placed with as the prior) and the distance between them where both saw the surface."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import open3d as o3d
from scipy.spatial import cKDTree

from auvpost import meshes

ICP_MAX_DISTANCE = 0.3  # m: the navigation places both models within decimetres of each other
SAMPLES = 30_000  # of each model, for the registration and the distances


def compare(range_mesh: o3d.geometry.TriangleMesh, photo_path: Path, *, spacing: float, box=None) -> dict:
    """Where the photogrammetric model (photo_path) lies over the range model (horizontally within a spacing of
    one of its vertices, in the box), its distance to the range surface after ICP: median and p95 (m), the
    share of its surface that overlaps, and how far the registration moved it."""
    photo = o3d.io.read_triangle_mesh(str(photo_path))
    if box is not None:
        photo = photo.crop(o3d.geometry.AxisAlignedBoundingBox(*box))
    if len(photo.triangles) == 0:
        return {"overlap_share": 0.0}
    photo_pts = meshes.sample(photo, SAMPLES)
    range_pts = meshes.sample(range_mesh, SAMPLES)
    icp = meshes.refine_registration(photo_pts, range_pts, max_distance=ICP_MAX_DISTANCE)
    moved = photo_pts @ icp[:3, :3].T + icp[:3, 3]
    near, _ = cKDTree(np.asarray(range_mesh.vertices)[:, :2]).query(moved[:, :2])
    overlap = moved[near <= spacing]
    if not len(overlap):
        return {"overlap_share": 0.0}
    shift = meshes.placement_error(photo_pts, icp)
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(range_mesh))
    distance = scene.compute_distance(o3d.core.Tensor(overlap.astype(np.float32))).numpy()
    return {"median_distance_m": round(float(np.median(distance)), 4),
            "p95_distance_m": round(float(np.percentile(distance, 95)), 4),
            "overlap_share": round(len(overlap) / len(moved), 4),
            "registration_shift_m": shift["placement_error_m"], "registration_turn_deg": shift["placement_error_deg"]}
