"""The navigation audit: a row of frames.csv per frame (the referenced pose against the navigation, and against
the simulator's truth where it is known) and the summary of audit.json (docs/reference.md)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from auvpost.geometry import apply_transform, transform_matrix
from auvpost.io.truth import load_trajectory, true_object_poses
from auvpost.referencing.config import ReferenceConfig
from auvpost.referencing.frame import FrameResult, in_view
from auvpost.referencing.sets import CpSet
from auvpost.vision.stereo import Rectifier

WRONG_ANGLE = 0.0066  # rad: an identified stereo point whose direction from the left camera lies farther than this
# from the true CP's (or which lies nearer to another CP) is another feature: a wrong identification; a depth error is
# not one. 3 px on the default 640 × 480 rig (f = 457 px), where the rule was set; an angle, so that the same physical
# offset counts the same on a finer rig (6 px at 1280 × 960, f = 914 px)


@dataclass
class Truth:
    """The simulator's truth for the audit: the vehicle track, the objects' poses, the scene for visibility."""

    track: object
    world_from_object: dict[str, np.ndarray]
    scene: object | None  # Open3D RaycastingScene of truth/scene.ply

    @classmethod
    def load(cls, folder: Path) -> Truth:
        import open3d as o3d

        poses = true_object_poses(folder / "objects.json")
        scene = None
        if (folder / "scene.ply").exists():
            scene = o3d.t.geometry.RaycastingScene()
            scene.add_triangles(o3d.t.io.read_triangle_mesh(str(folder / "scene.ply")))
        return cls(load_trajectory(folder / "trajectory.csv"), poses, scene)

    def body(self, t: float) -> np.ndarray | None:
        if not self.track.covered(np.array([t]))[0]:
            return None
        pos, quat, _ = self.track.interpolate(np.array([t]))
        return transform_matrix(pos[0], quat[0])

    def visible(self, origin: np.ndarray, pts: np.ndarray) -> np.ndarray:
        """Which world points a camera at origin sees unoccluded (within 3 cm of the first surface hit)."""
        if self.scene is None:
            return np.ones(len(pts), bool)
        import open3d as o3d

        d = pts - origin
        dist = np.linalg.norm(d, axis=1)
        rays = np.hstack([np.tile(origin, (len(pts), 1)), d / dist[:, None]]).astype(np.float32)
        return self.scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy() > dist - 0.03


def _yaw(m: np.ndarray) -> float:
    return float(np.degrees(np.arctan2(m[1, 0], m[0, 0])))


def _angle_diff(a: float, b: float) -> float:
    return float((a - b + 180.0) % 360.0 - 180.0)


def _stats(values: list[float]) -> dict[str, float] | None:
    v = np.abs(np.array([x for x in values if np.isfinite(x)]))
    if v.size == 0:
        return None
    return {"median": round(float(np.median(v)), 4), "p95": round(float(np.percentile(v, 95)), 4),
            "max": round(float(v.max()), 4), "n": int(v.size)}


def _pixel(K: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Rectified left image position of a point of the rectified left frame."""
    return K[:2, :2] @ (p[:2] / p[2]) + K[:2, 2]


def wrong_identification(K: np.ndarray, point: np.ndarray, true_point: np.ndarray, nearest_other: float) -> bool:
    """Whether an identified stereo point (rectified left frame, K its camera) is another feature than the CP truly
    at true_point, nearest_other (m) from the model's nearest other CP: off its direction by more than WRONG_ANGLE,
    or nearer to another CP; an error along the viewing ray (depth) is the stereo's, not a wrong identification."""
    return bool(np.linalg.norm(_pixel(K, point) - _pixel(K, true_point)) > WRONG_ANGLE * K[0, 0]
                or np.linalg.norm(point - true_point) > 0.5 * nearest_other)


def _nearest_other(points: np.ndarray) -> np.ndarray:
    d = np.linalg.norm(points[:, None] - points[None], axis=2)
    np.fill_diagonal(d, np.inf)
    return d.min(axis=1)


FRAME_FIELDS = ["t", "cp_set", "prior", "cps_in_view", "cloud_points", "identified", "cps", "referenced", "ambiguous",
                "alternatives", "reason", "x", "y", "z", "yaw_deg", "position_sigma_m", "nav_x", "nav_y", "nav_z",
                "nav_yaw_deg", "nav_error_m", "nav_depth_error_m", "nav_heading_error_deg", "true_x", "true_y", "true_z", "true_yaw_deg",
                "cps_visible_truth", "wrong_identifications", "position_error_vs_truth_m", "nav_error_vs_truth_m",
                "heading_error_vs_truth_deg", "nav_heading_error_vs_truth_deg"]


def frame_row(res: FrameResult, truth: Truth | None, sets: list[CpSet], rect: Rectifier,
         rect_from_body: np.ndarray, cal, rc: ReferenceConfig) -> dict:
    row: dict = {"t": round(res.t, 6), "cp_set": res.set_key, "prior": res.prior, "cps_in_view": res.cps_in_view,
                 "cloud_points": res.cloud_points, "identified": len(res.identified),
                 "referenced": int(res.pose is not None),
                 "ambiguous": int(res.ambiguous), "alternatives": "; ".join(res.alternatives), "reason": res.reason}
    s = next((x for x in sets if x.key == res.set_key), None)
    row["cps"] = " ".join(s.label(i) for i in sorted(res.identified)) if s is not None else ""
    world_from_body_nav = res.world_from_rect @ rect_from_body
    nav = None
    if s is not None:
        nav = np.linalg.inv(s.world_from_object) @ world_from_body_nav
        row.update({"nav_x": nav[0, 3], "nav_y": nav[1, 3], "nav_z": nav[2, 3], "nav_yaw_deg": _yaw(nav)})
    ref = res.object_from_body
    if ref is not None:
        row.update({"x": ref[0, 3], "y": ref[1, 3], "z": ref[2, 3], "yaw_deg": _yaw(ref),
                    "position_sigma_m": res.position_sigma,
                    "nav_error_m": np.linalg.norm(nav[:3, 3] - ref[:3, 3]), "nav_depth_error_m": nav[2, 3] - ref[2, 3],
                    "nav_heading_error_deg": _angle_diff(_yaw(nav), _yaw(ref))})
    if truth is not None:
        world_from_body = truth.body(res.t)
        if world_from_body is not None:
            row["cps_visible_truth"] = _visible_cps(truth, world_from_body, sets, rect, rect_from_body, cal, rc)
            if s is not None and s.object.id in truth.world_from_object:
                w_obj = truth.world_from_object[s.object.id]
                true = np.linalg.inv(w_obj) @ world_from_body
                row.update({"true_x": true[0, 3], "true_y": true[1, 3], "true_z": true[2, 3], "true_yaw_deg": _yaw(true),
                            "nav_error_vs_truth_m": np.linalg.norm(nav[:3, 3] - true[:3, 3]),
                            "nav_heading_error_vs_truth_deg": _angle_diff(_yaw(nav), _yaw(true))})
                if ref is not None:
                    row.update({"position_error_vs_truth_m": np.linalg.norm(ref[:3, 3] - true[:3, 3]),
                                "heading_error_vs_truth_deg": _angle_diff(_yaw(ref), _yaw(true))})
                if res.identified:
                    true_pts = apply_transform(rect_from_body @ np.linalg.inv(world_from_body) @ w_obj, s.points)
                    near = _nearest_other(s.points)
                    row["wrong_identifications"] = sum(wrong_identification(rect.K, p, true_pts[i], near[i])
                                                       for i, p in res.identified.items())
    return {k: (round(float(v), 5) if isinstance(v, (float, np.floating)) else v) for k, v in row.items()}


def _visible_cps(truth: Truth, world_from_body: np.ndarray, sets: list[CpSet], rect: Rectifier, rect_from_body: np.ndarray,
                 cal, rc: ReferenceConfig) -> int:
    """The most CPs of one set truly in view of both cameras and unoccluded (for the referenced-share audit; a set,
    not an object's union of sets, as the paper counts them)."""
    world_from_rect = world_from_body @ np.linalg.inv(rect_from_body)
    right_origin = apply_transform(world_from_rect, np.array([[rect.baseline, 0.0, 0.0]]))[0]
    best = 0
    for s in sets:
        if s.is_union or s.object.id not in truth.world_from_object:
            continue
        world = apply_transform(truth.world_from_object[s.object.id], s.points)
        cam = apply_transform(np.linalg.inv(world_from_rect), world)
        ok = in_view(cam, rect, cal.width, cal.height, rc)
        if ok.any():
            ok[ok] = truth.visible(world_from_rect[:3, 3], world[ok]) & truth.visible(right_origin, world[ok])
        best = max(best, int(ok.sum()))
    return best


def audit_summary(rows: list[dict], tally: dict, sets: list[CpSet], rc: ReferenceConfig, with_truth: bool) -> dict:
    referenced = [r for r in rows if r["referenced"]]
    audit = {
        "method": str(rc.method), "frames_total": len(rows) + tally["outside_navigation"],
        "frames_outside_navigation": tally["outside_navigation"],
        "frames_with_model_in_view": sum(1 for r in rows if r["cp_set"]),
        "frames_referenced": len(referenced), "frames_ambiguous": sum(r["ambiguous"] for r in rows),
        "frames_referenced_by_tracking": sum(1 for r in referenced if r["prior"] == "tracking"),
        "frames_by_cp_set": {s.key: sum(1 for r in referenced if r["cp_set"] == s.key) for s in sets},
        "nav_error_m": _stats([r["nav_error_m"] for r in referenced]),
        "nav_depth_error_m": _stats([r["nav_depth_error_m"] for r in referenced]),
        "nav_heading_error_deg": _stats([r["nav_heading_error_deg"] for r in referenced]),
        "predicted_position_sigma_m": _stats([r["position_sigma_m"] for r in referenced]),
        "per_cp_detection_rate": {
            key: {str(i): round(tally["identified"][key][i] / n, 3) if n else None for i, n in counts.items()}
            for key, counts in tally["in_view"].items()},
    }
    if with_truth:
        four = [r for r in rows if r.get("cps_visible_truth", 0) >= 4]
        audit.update({
            "wrong_identifications": int(sum(r.get("wrong_identifications", 0) for r in rows)),
            "frames_with_4_cps_visible": len(four),
            "referenced_share_of_those": round(sum(r["referenced"] for r in four) / len(four), 4) if four else None,
            "position_error_vs_truth_m": _stats([r.get("position_error_vs_truth_m", np.nan) for r in referenced]),
            "nav_error_vs_truth_m": _stats([r.get("nav_error_vs_truth_m", np.nan) for r in referenced]),
            "heading_error_vs_truth_deg": _stats([r.get("heading_error_vs_truth_deg", np.nan) for r in referenced]),
            "nav_heading_error_vs_truth_deg": _stats([r.get("nav_heading_error_vs_truth_deg", np.nan) for r in referenced]),
        })
    return audit
