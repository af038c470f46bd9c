"""What the range sensor could see of a true surface: a point is seen when it lies in some ping's footprint (its
window of angles, widened by half the footprint's thickness, out to its farthest return) with nothing of the truth
between it and the sensor. Recall is measured on these points only, as photogrammetry's is on what its cameras
saw."""

from __future__ import annotations

import numpy as np
import open3d as o3d

from auvpost.surface.points import Returns

OCCLUSION_TOLERANCE = 0.05  # m: a ray that meets the truth this close before the point still sees it


def seen_by_sensor(points: np.ndarray, truth: o3d.geometry.TriangleMesh, returns: Returns, thickness: float) -> np.ndarray:
    """(N,) True where some ping of `returns` sees the point; thickness (m) widens each window (a fan's beams are
    as wide as that at the surface)."""
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(truth))
    fp = returns.footprints
    seen = np.zeros(len(points), bool)
    for k in range(len(fp)):
        idx = np.nonzero(~seen)[0]
        d = points[idx] - fp.origins[k]
        dist = np.linalg.norm(d, axis=1)
        near = (dist > 0) & (dist <= fp.reach[k] + thickness) & (d @ fp.axes[k] > 0)
        idx, d, dist = idx[near], d[near], dist[near]
        direction = d / dist[:, None]
        alpha, beta = fp.angles(k, direction)
        margin = thickness / 2 / dist
        inside = ((alpha >= fp.alpha[k, 0] - margin) & (alpha <= fp.alpha[k, 1] + margin)
                  & (beta >= fp.beta[k, 0] - margin) & (beta <= fp.beta[k, 1] + margin))
        idx, dist, direction = idx[inside], dist[inside], direction[inside]
        if not len(idx):
            continue
        rays = np.hstack([np.broadcast_to(fp.origins[k], (len(idx), 3)), direction]).astype(np.float32)
        hit = scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy()
        seen[idx[hit >= dist - OCCLUSION_TOLERANCE]] = True
    return seen
