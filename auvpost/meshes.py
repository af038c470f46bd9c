"""Meshes of any origin (photographs, range sensors): cleaning, and accuracy against the truth, Tanks-and-Temples
style — precision / recall / F-score at distance thresholds, DTU-style median accuracy and completeness. Precision
and accuracy measure the model against the whole true surface (a model point on a true surface is right whether
or not the truth counts it as seen); recall and completeness measure the surfaces the sensors could see."""

from __future__ import annotations

import numpy as np
import open3d as o3d
from scipy.spatial import cKDTree

TAUS = (0.01, 0.02, 0.05)  # m: the photogrammetric thresholds
SAMPLE_SPACING = 0.01  # m between truth samples


def clean(mesh: o3d.geometry.TriangleMesh, target_triangles: int, box=None) -> o3d.geometry.TriangleMesh:
    """Crop, drop small pieces and degenerate faces, decimate to the target."""
    if box is not None:
        mesh = mesh.crop(o3d.geometry.AxisAlignedBoundingBox(*box))
    mesh.remove_degenerate_triangles()
    mesh.remove_duplicated_triangles()
    mesh.remove_duplicated_vertices()
    if len(mesh.triangles):
        clusters, counts, _ = mesh.cluster_connected_triangles()
        clusters, counts = np.asarray(clusters), np.asarray(counts)
        mesh.remove_triangles_by_mask(counts[clusters] < max(50, 0.01 * counts.max()))
        mesh.remove_unreferenced_vertices()
    if len(mesh.triangles) > target_triangles:
        mesh = mesh.simplify_quadric_decimation(target_triangles)
    mesh.remove_unreferenced_vertices()
    mesh.compute_vertex_normals()
    return mesh


def sample(mesh: o3d.geometry.TriangleMesh, count: int) -> np.ndarray:
    """Uniform surface samples, the same ones every run."""
    o3d.utility.random.seed(0)
    return np.asarray(mesh.sample_points_uniformly(number_of_points=count).points)


def sample_count(mesh: o3d.geometry.TriangleMesh, spacing: float = SAMPLE_SPACING) -> int:
    return int(min(2_000_000, max(1000, mesh.get_surface_area() / spacing ** 2)))


def refine_registration(model_pts: np.ndarray, truth_pts: np.ndarray, max_distance: float = 0.05) -> np.ndarray:
    """Rigid ICP (point to point) of the model onto the truth; 4 × 4."""
    src = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(model_pts))
    dst = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(truth_pts))
    result = o3d.pipelines.registration.registration_icp(
        src, dst, max_distance, np.eye(4), o3d.pipelines.registration.TransformationEstimationPointToPoint(),
        o3d.pipelines.registration.ICPConvergenceCriteria(max_iteration=50))
    return np.asarray(result.transformation)


def placement_error(vertices: np.ndarray, model_to_truth: np.ndarray) -> dict:
    """Where the delivered model sits, not only its shape: how far the alignment onto the truth moves its vertices
    (RMS, m) and turns it (deg). The F-scores are measured after that alignment."""
    moved = vertices @ model_to_truth[:3, :3].T + model_to_truth[:3, 3] - vertices
    rotation = model_to_truth[:3, :3] / np.cbrt(np.linalg.det(model_to_truth[:3, :3]))  # the scale taken out
    angle = np.degrees(np.arccos(np.clip((np.trace(rotation) - 1.0) / 2.0, -1.0, 1.0)))
    return {"placement_error_m": round(float(np.sqrt(np.mean(np.sum(moved ** 2, axis=1)))), 4),
            "placement_error_deg": round(float(angle), 3)}


def evaluate(model: o3d.geometry.TriangleMesh, truth: o3d.geometry.TriangleMesh, truth_pts: np.ndarray, *,
             taus: tuple[float, ...] = TAUS) -> dict:
    """Distances both ways: the model's surface samples to the true surface, the seen truth samples to the model.
    A model with no surface where it is evaluated scores 0 (nothing right, nothing covered)."""
    if len(model.triangles) == 0 or len(truth_pts) == 0:
        zero = {f"{tau:g}": 0.0 for tau in taus}
        return {"accuracy_median_m": None, "completeness_median_m": None, "precision": dict(zero), "recall": dict(zero),
                "fscore": dict(zero)}
    mp = sample(model, sample_count(model))
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(truth))
    acc = scene.compute_distance(o3d.core.Tensor(mp.astype(np.float32))).numpy()
    comp, _ = cKDTree(mp).query(truth_pts, k=1)
    out = {"accuracy_median_m": float(np.median(acc)), "completeness_median_m": float(np.median(comp)),
           "precision": {}, "recall": {}, "fscore": {}}
    for tau in taus:
        p, r = float((acc < tau).mean()), float((comp < tau).mean())
        key = f"{tau:g}"
        out["precision"][key], out["recall"][key] = round(p, 4), round(r, 4)
        out["fscore"][key] = round(2 * p * r / (p + r), 4) if p + r > 0 else 0.0
    return out
