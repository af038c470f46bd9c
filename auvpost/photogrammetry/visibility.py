"""Which surface points the cameras saw: in an image, unoccluded by the surface, within a range. The truth the
model is measured against and the model itself are both limited to what the cameras saw within max_depth."""

from __future__ import annotations

import numpy as np
import open3d as o3d

from auvpost.geometry import project_to_camera

OCCLUSION_TOLERANCE = 0.005  # m: a ray that hits an exact surface this close before the point still sees it


def seen_within(points: np.ndarray, surface: o3d.geometry.TriangleMesh, poses: list[np.ndarray], cal,
                max_range: float, *, occlusion_tolerance: float = OCCLUSION_TOLERANCE) -> np.ndarray:
    """(N,) bool: the points some camera (world ← camera poses, calibration cal) sees within max_range, with the
    surface as the occluder (a ray that hits it less than occlusion_tolerance before the point still sees it)."""
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(surface))
    seen = np.zeros(len(points), bool)
    for pose in poses:
        v, dist, z, u, w = project_to_camera(points, pose, cal.K)
        cand = ~seen & (z > 0) & (u >= 0) & (u < cal.width) & (w >= 0) & (w < cal.height) & (dist <= max_range)
        idx = np.flatnonzero(cand)
        if len(idx) == 0:
            continue
        rays = np.hstack([np.broadcast_to(pose[:3, 3], (len(idx), 3)), v[idx] / dist[idx, None]]).astype(np.float32)
        hit = scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy()
        seen[idx[hit >= dist[idx] - occlusion_tolerance]] = True
    return seen
