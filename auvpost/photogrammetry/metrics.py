"""Accuracy of a model against the truth, Tanks-and-Temples style: the model registered to the truth (similarity
from the camera centres, refined by ICP), precision / recall / F-score at distance thresholds, DTU-style median
accuracy and completeness. Precision and accuracy measure the model against the whole true surface (a model point
on a true surface is right whether or not the truth counts it as seen); recall and completeness measure the
surfaces the cameras could see against the model."""

from __future__ import annotations

import numpy as np
import open3d as o3d
from scipy.spatial import cKDTree

from auvpost.photogrammetry.visibility import seen_within

TAUS = (0.01, 0.02, 0.05)
SAMPLE_SPACING = 0.01  # m between truth samples


def sample(mesh: o3d.geometry.TriangleMesh, count: int) -> np.ndarray:
    """Uniform surface samples, the same ones every run."""
    o3d.utility.random.seed(0)
    return np.asarray(mesh.sample_points_uniformly(number_of_points=count).points)


def _count(mesh: o3d.geometry.TriangleMesh) -> int:
    return int(min(2_000_000, max(1000, mesh.get_surface_area() / SAMPLE_SPACING ** 2)))


def visible_samples(truth: o3d.geometry.TriangleMesh, poses: list[np.ndarray], cal, max_depth: float,
                    box: tuple[np.ndarray, np.ndarray] | None) -> np.ndarray:
    """Points of the truth surface (in the box) that some image sees unoccluded within max_depth."""
    if box is not None:
        truth = truth.crop(o3d.geometry.AxisAlignedBoundingBox(*box))
    pts = sample(truth, _count(truth))
    return pts[seen_within(pts, truth, poses, cal, max_depth)]


def refine_registration(model_pts: np.ndarray, truth_pts: np.ndarray, max_distance: float = 0.05) -> np.ndarray:
    """Rigid ICP (point to point) of the model onto the truth; 4 × 4."""
    src = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(model_pts))
    dst = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(truth_pts))
    result = o3d.pipelines.registration.registration_icp(
        src, dst, max_distance, np.eye(4), o3d.pipelines.registration.TransformationEstimationPointToPoint(),
        o3d.pipelines.registration.ICPConvergenceCriteria(max_iteration=50))
    return np.asarray(result.transformation)


def placement_error(vertices: np.ndarray, model_to_truth: np.ndarray) -> dict:
    """Where the delivered model sits, not only its shape: how far the alignment onto the truth (similarity, then
    ICP) moves its vertices (RMS, m) and turns it (deg). The F-scores are measured after that alignment."""
    moved = vertices @ model_to_truth[:3, :3].T + model_to_truth[:3, 3] - vertices
    rotation = model_to_truth[:3, :3] / np.cbrt(np.linalg.det(model_to_truth[:3, :3]))  # the scale taken out
    angle = np.degrees(np.arccos(np.clip((np.trace(rotation) - 1.0) / 2.0, -1.0, 1.0)))
    return {"placement_error_m": round(float(np.sqrt(np.mean(np.sum(moved ** 2, axis=1)))), 4),
            "placement_error_deg": round(float(angle), 3)}


def evaluate(model: o3d.geometry.TriangleMesh, truth: o3d.geometry.TriangleMesh, truth_pts: np.ndarray) -> dict:
    """Distances both ways: the model's surface samples to the true surface, the visible truth samples to the model.
    A model with no surface where it is evaluated scores 0 (nothing right, nothing covered)."""
    if len(model.triangles) == 0:
        zero = {f"{tau:g}": 0.0 for tau in TAUS}
        return {"accuracy_median_m": None, "completeness_median_m": None, "precision": dict(zero), "recall": dict(zero),
                "fscore": dict(zero)}
    mp = sample(model, _count(model))
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(truth))
    acc = scene.compute_distance(o3d.core.Tensor(mp.astype(np.float32))).numpy()
    comp, _ = cKDTree(mp).query(truth_pts, k=1)
    out = {"accuracy_median_m": float(np.median(acc)), "completeness_median_m": float(np.median(comp)),
           "precision": {}, "recall": {}, "fscore": {}}
    for tau in TAUS:
        p, r = float((acc < tau).mean()), float((comp < tau).mean())
        key = f"{tau:g}"
        out["precision"][key], out["recall"][key] = round(p, 4), round(r, 4)
        out["fscore"][key] = round(2 * p * r / (p + r), 4) if p + r > 0 else 0.0
    return out
