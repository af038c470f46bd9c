"""Returns → a surface: outliers dropped, normals turned towards the sensor that saw them, screened Poisson,
the surface Poisson invents far from any return cut away, cropped and cleaned."""

from __future__ import annotations

import numpy as np
import open3d as o3d
from scipy.spatial import cKDTree

from auvpost.meshes import clean
from auvpost.surface.config import ModelConfig
from auvpost.surface.errors import SurfaceError
from auvpost.surface.points import Returns

MIN_RETURNS = 50


def filtered(returns: Returns, spacing: float, config: ModelConfig) -> o3d.geometry.PointCloud:
    """The returns as a point cloud with normals: stray echoes out (statistical filter), each normal fitted over
    config.normal_radius and turned to face the sensor positions the returns were seen from."""
    if len(returns.points) < MIN_RETURNS:
        raise SurfaceError(f"only {len(returns.points)} returns where the model is made (at least {MIN_RETURNS} needed)",
                           hint="check the object (--object), its region and the sonar topic")
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(returns.points))
    kept = np.asarray(pcd.remove_statistical_outlier(config.outlier_neighbours, config.outlier_std)[1], int)
    pcd = pcd.select_by_index(kept)
    origins = returns.origins[kept]
    radius = config.normal_radius or 4.0 * spacing
    pcd.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=radius, max_nn=30))
    normals = np.asarray(pcd.normals)
    towards = origins - np.asarray(pcd.points)
    normals[np.sum(normals * towards, axis=1) < 0] *= -1.0
    pcd.normals = o3d.utility.Vector3dVector(normals)
    return pcd


def surface(pcd: o3d.geometry.PointCloud, spacing: float, config: ModelConfig,
            box: tuple[np.ndarray, np.ndarray] | None) -> o3d.geometry.TriangleMesh:
    """Screened Poisson over the filtered returns, cut to within trim_distance of them and to the box."""
    mesh, _ = o3d.geometry.TriangleMesh.create_from_point_cloud_poisson(pcd, depth=config.poisson_depth)
    points = np.asarray(pcd.points)
    distance, _ = cKDTree(points).query(np.asarray(mesh.vertices), k=1)
    mesh.remove_vertices_by_mask(distance > (config.trim_distance or 3.0 * spacing))
    if box is None:
        box = (points.min(axis=0) - spacing, points.max(axis=0) + spacing)
    mesh = clean(mesh, config.target_triangles, box)
    if len(mesh.triangles) == 0:
        raise SurfaceError("the range model is empty after trimming", hint="raise model.trim_distance or model.spacing")
    return mesh


def height_colours(mesh: o3d.geometry.TriangleMesh) -> np.ndarray:
    """(N, 3) uint8 vertex colours: a perceptually uniform map (viridis) of the vertices' heights."""
    from matplotlib import colormaps

    z = np.asarray(mesh.vertices)[:, 2]
    span = np.ptp(z) if len(z) else 0.0
    u = (z - z.min()) / span if span > 0 else np.zeros_like(z)
    return (colormaps["viridis"](u)[:, :3] * 255).astype(np.uint8)
