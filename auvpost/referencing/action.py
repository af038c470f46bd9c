"""`auvpost reference`: stereo referencing of the vehicle to the objects' CP models over a dive, and the audit of the
navigation against it (ALGORITHMS.md §4, docs/reference.md). Frames are streamed; only a row per frame is kept."""

from __future__ import annotations

import csv
import io
import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

import numpy as np
from scipy.spatial.transform import Rotation
from scipy.stats import chi2

from auvpost.config import Config, as_dict
from auvpost.errors import read_yaml
from auvpost.geometry import project_to_camera, transform_matrix
from auvpost.io.bag import DiveLog
from auvpost.io.dive import DiveInput
from auvpost.io.objects import ObjectModel, load_objects
from auvpost.io.records import Role
from auvpost.io.workspace import StepResult, Workspace, write_json, write_text
from auvpost.io.nav import camera_poses
from auvpost.progress import progress
from auvpost.referencing.config import Method, ReferenceConfig
from auvpost.referencing.errors import ReferencingError
from auvpost.referencing.identify import identify_clique, identify_exhaustive
from auvpost.referencing.pose import Pose, fit_rigid, skew
from auvpost.io.truth import load_trajectory, load_true_objects
from auvpost.vision.stereo import Rectifier, StereoCloud, stereo_cloud

STEP = "reference"
MIN_CLOUD_PRIOR_SIGMA = 0.05  # m: the a-priori gate never gets tighter than this
TRACKING_PASSES = 3  # retries under the tracking prior, while they add referenced frames
WRONG_PIXELS = 3.0  # px: an identified stereo point whose image lies farther than this from the true CP's image (or
# which lies nearer to another CP) is another feature: a wrong identification; a depth error is not one
CHI2_CONFIDENCE = 0.999  # a fit whose whitened residuals exceed this χ² quantile contradicts the stereo error model


@dataclass(frozen=True)
class CpSet:
    """One CP set of an object with what the frame loop needs: the points, ids and the set's targets."""

    object: ObjectModel
    set_id: str
    ids: np.ndarray  # CP numbers
    points: np.ndarray  # (N, 3) object frame
    targets: np.ndarray  # (T, 3) object frame, the targets that link to this set
    world_from_object: np.ndarray  # a-priori

    @property
    def key(self) -> str:
        return f"{self.object.id}/{self.set_id}"


def cp_sets_of(objects: list[ObjectModel]) -> list[CpSet]:
    out = []
    for obj in objects:
        w = transform_matrix(obj.position, obj.orientation)
        for sid, pts in obj.cp_sets.items():
            ids = np.array(sorted(pts))
            targets = np.array([t.position for t in obj.targets if t.cp_set == sid]).reshape(-1, 3)
            out.append(CpSet(obj, sid, ids, np.array([pts[i] for i in ids]), targets, w))
    return out


def _apply(m: np.ndarray, p: np.ndarray) -> np.ndarray:
    return p @ m[:3, :3].T + m[:3, 3]


def _in_view(cam_pts: np.ndarray, rect: Rectifier, width: int, height: int, cfg: ReferenceConfig) -> np.ndarray:
    """Which points (rectified left frame) project inside both rectified images, in range."""
    _, _, z, u, v = project_to_camera(cam_pts, np.eye(4), rect.K)
    ur = u - rect.K[0, 0] * rect.baseline / np.where(z > 1e-9, z, 1e-9)
    m = cfg.image_margin
    return (z > 0.3) & (z <= cfg.max_range) & (u >= m) & (ur >= m) & (u < width - m) & (v >= m) & (v < height - m)


def _order_sets(sets: list[CpSet], counts: list[int], rect_from_world: np.ndarray, priors: dict[str, Prior]) -> list[int]:
    """Sets in view, the one nearest to its target first (paper §3): a target's distance from the optical axis."""
    def axis_distance(s: CpSet) -> float:
        if len(s.targets) == 0:
            return np.inf
        p = _apply(rect_from_world @ priors[s.object.id].world_from_object, s.targets)
        lateral = np.hypot(p[:, 0], p[:, 1])
        return float(np.min(np.where(p[:, 2] > 0, lateral, np.inf)))
    return sorted([k for k, c in enumerate(counts) if c >= 3], key=lambda k: (axis_distance(sets[k]), -counts[k]))


@dataclass(frozen=True)
class Prior:
    """Where an object is believed to be before a frame's stereo is looked at: world ← object, the k-σ gate of each
    of a set's CPs (m), the 1-σ of the object's heading (rad) and how many CPs a frame must identify under it.
    `database`: objects.yaml's pose and σ with the navigation's; `tracking`: the pose a nearby referenced frame
    gave, carried over by the navigation's short-term (relative) accuracy."""

    world_from_object: np.ndarray
    sigma: float  # m, 1-σ of the position part
    rotation_sigma: float  # rad
    min_points: int
    source: str

    def gate(self, s: CpSet, k: float) -> np.ndarray:
        lever = np.linalg.norm(s.points, axis=1)
        return np.maximum(k * np.sqrt(self.sigma ** 2 + (self.rotation_sigma * lever) ** 2), MIN_CLOUD_PRIOR_SIGMA)


def database_prior(obj: ObjectModel, world_from_object: np.ndarray, nav_sigma: float, cfg: ReferenceConfig) -> Prior:
    sigma = np.sqrt(2 * obj.position_sigma ** 2 + obj.depth_sigma ** 2 + 3 * nav_sigma ** 2)
    return Prior(world_from_object, float(sigma), float(np.deg2rad(np.hypot(obj.yaw_sigma_deg, cfg.nav_heading_sigma_deg))),
                 cfg.min_points, "database")


def tracking_prior(world_from_object: np.ndarray, dt: float, cfg: ReferenceConfig) -> Prior:
    sigma = cfg.tracking_sigma + cfg.tracking_drift * abs(dt)
    return Prior(world_from_object, sigma, float(np.deg2rad(cfg.tracking_heading_sigma_deg)), cfg.tracking_min_points,
                 "tracking")


@dataclass
class FrameResult:
    t: float
    world_from_rect: np.ndarray  # the left camera (rectified) from the navigation
    set_key: str = ""
    prior: str = ""  # the prior it was referenced under
    cps_in_view: int = 0
    in_view: tuple[int, ...] = ()  # CPs of set_key predicted in view
    cloud_points: int = 0
    identified: dict[int, np.ndarray] = field(default_factory=dict)  # CP number → its stereo point (rectified frame)
    ambiguous: bool = False
    alternatives: list[str] = field(default_factory=list)  # the other equally good assignments (CP numbers)
    reason: str = ""
    pose: Pose | None = None  # object ← rectified left camera
    object_from_body: np.ndarray | None = None
    position_sigma: float = float("nan")  # m, RMS 3-D σ of the referenced vehicle position

    @property
    def world_from_object(self) -> np.ndarray:
        """The object's pose this frame's referencing implies (navigation ∘ stereo)."""
        return self.world_from_rect @ np.linalg.inv(self.pose.matrix)


def _yaw(m: np.ndarray) -> float:
    return float(np.degrees(np.arctan2(m[1, 0], m[0, 0])))


def _angle_diff(a: float, b: float) -> float:
    return float((a - b + 180.0) % 360.0 - 180.0)


def reference_frame(t: float, cloud_of, sets: list[CpSet], priors: dict[str, Prior], rect: Rectifier,
                    world_from_rect: np.ndarray, rect_from_body: np.ndarray, size: tuple[int, int], cfg: ReferenceConfig
                    ) -> FrameResult:
    """One stereo pair: the CP sets in view under their object's prior, the cloud, identification and pose, trying
    the sets nearest to their target first."""
    rect_from_world = np.linalg.inv(world_from_rect)
    sets = [s for s in sets if s.object.id in priors]
    predicted = [_apply(rect_from_world @ priors[s.object.id].world_from_object, s.points) for s in sets]
    views = [_in_view(p, rect, *size, cfg) for p in predicted]
    order = _order_sets(sets, [int(v.sum()) for v in views], rect_from_world, priors)
    res = FrameResult(t, world_from_rect)
    if not order:
        res.reason = "no CP set in view"
        return res
    cloud = cloud_of()
    for k in order:
        s = sets[k]
        attempt = _identify_set(s, priors[s.object.id], predicted[k], world_from_rect, cloud, cfg)
        attempt.t, attempt.world_from_rect, attempt.cloud_points = t, world_from_rect, len(cloud.points)
        attempt.cps_in_view, attempt.in_view = int(views[k].sum()), tuple(int(i) for i in s.ids[views[k]])
        if not res.set_key or attempt.pose is not None:
            res = attempt
        if res.pose is not None:
            break
    if res.pose is not None:
        res.object_from_body = res.pose.matrix @ rect_from_body
        lever = (res.pose.R @ rect_from_body[:3, 3])
        jac = np.hstack([-skew(lever), np.eye(3)])  # vehicle position = t + R·lever, perturbed R ← exp([δ]×) R
        res.position_sigma = float(np.sqrt(np.trace(jac @ res.pose.cov @ jac.T)))
    return res


def _consistent_fit(model, pts, cov, a: dict[int, int], rotation, rotation_sigma, min_points: int, k: float):
    """Fit the assignment; while its χ² contradicts the stereo error model, drop the worst point (a clutter corner
    the clique took in). None when fewer than min_points remain or the pose turns the object's axes further
    from the prior than k σ (the prior's heading σ and the fit's rotation σ)."""
    while len(a) >= max(min_points, 3):
        j = np.array(sorted(a))
        i = np.array([a[x] for x in j])
        try:
            pose = fit_rigid(model[i], pts[j], cov[j])
        except ReferencingError:
            return None
        w = pose.whitened
        if w.sum() <= chi2.ppf(CHI2_CONFIDENCE, 3 * len(j) - 6):
            # the turn from the prior, against the prior's heading σ and the fit's own rotation σ together
            turn = np.linalg.norm(Rotation.from_matrix(pose.R @ rotation.T).as_rotvec())
            fit_sigma = np.sqrt(np.linalg.eigvalsh(pose.cov[:3, :3])[-1])
            return (a, pose) if turn <= k * np.hypot(rotation_sigma, fit_sigma) else None
        del a[int(j[np.argmax(w)])]
    return None


def _within_gate(cloud: StereoCloud, predicted: np.ndarray, sigma: np.ndarray, k: float) -> np.ndarray:
    """(M, N): cloud point j may be CP i — within k σ of the prediction, σ combining the prior's (isotropic, per
    CP) with the point's own stereo covariance (long along its viewing ray)."""
    diff = cloud.points[:, None, :] - predicted[None, :, :]
    cov = cloud.cov[:, None] + (sigma ** 2)[None, :, None, None] * np.eye(3)
    return np.einsum("jia,jiab,jib->ji", diff, np.linalg.inv(cov), diff) <= k * k


class Fit(NamedTuple):
    """A consistent assignment (cloud index → CP index), its pose, the prior's predicted CPs placed by that pose,
    and their largest distance from the model in gate units (≤ 1: the pose agrees with the prior)."""

    assignment: dict[int, int]
    pose: Pose
    placed: np.ndarray
    gate_ratio: float


def _identify_set(s: CpSet, prior: Prior, predicted: np.ndarray, world_from_rect: np.ndarray, cloud: StereoCloud,
                  cfg: ReferenceConfig) -> FrameResult:
    res = FrameResult(0.0, world_from_rect, s.key, prior.source)
    if len(cloud.points) < 3:
        res.reason = "fewer than 3 stereo points"
        return res
    gate = prior.gate(s, cfg.prior_k)
    allowed = _within_gate(cloud, predicted, gate / cfg.prior_k, cfg.prior_k)
    cand = np.flatnonzero(allowed.any(axis=1))
    if len(cand) < 3:
        res.reason = "fewer than 3 stereo points near the CPs"
        return res
    pts, cov = cloud.points[cand], cloud.cov[cand]
    rotation = (np.linalg.inv(prior.world_from_object) @ world_from_rect)[:3, :3]  # object ← camera, from the prior
    if cfg.method is Method.EXHAUSTIVE:
        sigma = float(np.median(np.sqrt(np.linalg.eigvalsh(cov)[:, -1])))
        ident = identify_exhaustive(s.points, pts, sigma=sigma, max_checks=cfg.exhaustive_max_checks)
        if not ident.finished:
            res.reason = "exhaustive search hit its check budget"
            return res
    else:
        ident = identify_clique(s.points, pts, cov=cov, allowed=allowed[cand], rotation=rotation,
                                rotation_sigma=prior.rotation_sigma)
    if not ident.assignments:
        res.reason = "no coherent CP assignment"
        return res
    fits = []
    for a in ident.assignments:
        fit = _consistent_fit(s.points, pts, cov, dict(a), rotation, prior.rotation_sigma, prior.min_points, cfg.prior_k)
        if fit is not None:
            # where this assignment's pose puts the prior's predicted CPs: its distance from the model, in gate units
            placed = _apply(fit[1].matrix, predicted)
            fits.append(Fit(*fit, placed, float(np.max(np.linalg.norm(placed - s.points, axis=1) / gate))))
    if not fits:
        res.reason = f"no assignment of {prior.min_points} or more CPs fits the stereo error model and the prior heading"
        return res
    # assignments that differ only in which of two close cloud points a CP took give the same pose: one answer
    # (the best fitting); assignments with distinct poses are a true ambiguity (a symmetric model)
    distinct: list[Fit] = []
    for fit in sorted(fits, key=lambda f: f.pose.rms):
        if all(np.max(np.linalg.norm(fit.placed - d.placed, axis=1)) > cfg.same_pose_tolerance for d in distinct):
            distinct.append(fit)
    res.ambiguous = len(distinct) > 1
    res.alternatives = [" ".join(str(int(s.ids[i])) for i in sorted(d.assignment.values())) for d in distinct[1:]]
    inside = [d for d in distinct if d.gate_ratio <= 1.0]
    if not inside:
        res.reason = "the referenced pose is outside the prior's gate"
        return res
    if len(inside) > 1:
        res.reason = "ambiguous: several assignments agree with the prior"
        return res
    a, pose = inside[0].assignment, inside[0].pose
    res.identified = {int(s.ids[i]): pts[j] for j, i in a.items()}
    res.pose = pose
    return res


@dataclass
class Truth:
    """The simulator's truth for the audit: the vehicle track, the objects' poses, the scene for visibility."""

    track: object
    world_from_object: dict[str, np.ndarray]
    scene: object | None  # Open3D RaycastingScene of truth/scene.ply

    @classmethod
    def load(cls, folder: Path) -> Truth:
        import open3d as o3d

        objs = load_true_objects(folder / "objects.json")
        poses = {o["id"]: transform_matrix(np.array(o["position"]), np.array(o["orientation"])) for o in objs}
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


def _stats(values: list[float]) -> dict[str, float] | None:
    v = np.abs(np.array([x for x in values if np.isfinite(x)]))
    if v.size == 0:
        return None
    return {"median": round(float(np.median(v)), 4), "p95": round(float(np.percentile(v, 95)), 4),
            "max": round(float(v.max()), 4), "n": int(v.size)}


def _pixel(rect: Rectifier, p: np.ndarray) -> np.ndarray:
    """Rectified left image position of a point of the rectified left frame."""
    return rect.K[:2, :2] @ (p[:2] / p[2]) + rect.K[:2, 2]


def _nearest_other(points: np.ndarray) -> np.ndarray:
    d = np.linalg.norm(points[:, None] - points[None], axis=2)
    np.fill_diagonal(d, np.inf)
    return d.min(axis=1)


FRAME_FIELDS = ["t", "cp_set", "prior", "cps_in_view", "cloud_points", "identified", "cps", "referenced", "ambiguous",
                "alternatives", "reason", "x", "y", "z", "yaw_deg", "position_sigma_m", "nav_x", "nav_y", "nav_z",
                "nav_yaw_deg", "nav_error_m", "nav_depth_error_m", "nav_heading_error_deg", "true_x", "true_y", "true_z", "true_yaw_deg",
                "cps_visible_truth", "wrong_identifications", "position_error_vs_truth_m", "nav_error_vs_truth_m",
                "heading_error_vs_truth_deg", "nav_heading_error_vs_truth_deg"]


def run(dive: DiveInput, ws: Workspace, config: Config, *, refine_model: Path | None = None, force: bool = False
        ) -> StepResult:
    """Reference every stereo pair of the dive to the CP models of its objects.yaml; WS/reference/
    (docs/reference.md). With refine_model, also write the object file keeping only the reliable CPs."""
    rc = config.reference
    if dive.objects is None:
        raise ReferencingError(f"no object file for {dive.log}", hint="give --objects objects.yaml (the CP models)")
    sets = cp_sets_of(load_objects(dive.objects))
    if not sets:
        raise ReferencingError(f"{dive.objects} has no CP sets", hint="add cp_sets to the objects (docs/objects.md)")
    inputs = {"log": dive.log, "objects": dive.objects}
    if dive.truth is not None:
        inputs.update({"truth_trajectory": dive.truth / "trajectory.csv", "truth_objects": dive.truth / "objects.json"})

    def build(out: Path) -> None:
        t0 = time.perf_counter()
        truth_data = Truth.load(dive.truth) if dive.truth is not None else None
        with DiveLog(dive.log, options=config.ingest) as log:
            rows, tally = _reference_dive(log, sets, rc, truth_data)
        audit = _audit(rows, tally, sets, rc, truth_data is not None)
        audit["seconds"] = round(time.perf_counter() - t0, 2)
        buf = io.StringIO()
        writer = csv.DictWriter(buf, FRAME_FIELDS, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
        write_text(out / "frames.csv", buf.getvalue())
        write_json(out / "audit.json", audit)

    result = ws.run_step(STEP, inputs=inputs, config=as_dict(rc), build=build, force=force)
    if refine_model is not None:
        audit = json.loads((result.directory / "audit.json").read_text())
        write_refined_model(dive.objects, Path(refine_model), audit["per_cp_detection_rate"], rc.refine_min_rate)
    return result


def _reference_dive(log: DiveLog, sets: list[CpSet], rc: ReferenceConfig, truth: Truth | None):
    """Both passes over the stereo pairs (streamed; a row per frame is kept): every frame under the database
    prior, then the frames left unreferenced near a referenced one under the tracking prior."""
    left, right, body_from_left, body_from_right = log.stereo_rig()
    rect = Rectifier.from_calibrations(left, right, np.linalg.inv(body_from_right) @ body_from_left)
    left_from_rect = rect.left_from_rect
    rect_from_body = np.linalg.inv(body_from_left @ left_from_rect)
    track = log.nav_track()
    nav_sigma = rc.nav_sigma if rc.nav_sigma is not None else track.position_sigma()
    if not np.isfinite(nav_sigma):
        raise ReferencingError("the navigation has no covariance to size the a-priori gate",
                               hint="set reference.nav_sigma (m)")
    objects = {s.object.id: s for s in sets}
    database = {oid: database_prior(s.object, s.world_from_object, nav_sigma, rc) for oid, s in objects.items()}
    size = (left.width, left.height)

    def frames(description: str, wanted=None):
        total = sum(t.count for t in log.topics() if t.name == log.topic_for(Role.STEREO_LEFT))
        with progress(description, total=total) as advance:
            for frame in log.stereo(start=rc.start, stop=rc.stop):
                advance(1)
                if wanted is not None and frame.t not in wanted:
                    continue
                if not track.covered(np.array([frame.t]))[0]:
                    yield frame, None
                    continue
                cams = camera_poses(track, body_from_left, np.array([frame.t]), left)
                yield frame, cams.world_from_camera(0) @ left_from_rect

    def cloud_of(frame):
        return lambda: stereo_cloud(frame.left, frame.right, rect, rc.stereo)

    results: dict[float, FrameResult] = {}
    outside = 0
    for frame, world_from_rect in frames("referencing stereo pairs"):
        if world_from_rect is None:
            outside += 1
            continue
        results[frame.t] = reference_frame(frame.t, cloud_of(frame), sets, database, rect, world_from_rect,
                                           rect_from_body, size, rc)
    _reject_inconsistent(results, rc)
    for _ in range(TRACKING_PASSES):  # frames referenced by tracking are anchors for the next pass
        retry = _tracking_priors(results, objects, rc)
        added = 0
        for frame, world_from_rect in frames("referencing by tracking", set(retry)) if retry else ():
            res = reference_frame(frame.t, cloud_of(frame), sets, retry[frame.t], rect, world_from_rect,
                                  rect_from_body, size, rc)
            if res.pose is not None:
                results[frame.t] = res
                added += 1
        if not added:
            break
    rows = [_row(results[t], truth, sets, rect, rect_from_body, left, rc) for t in sorted(results)]
    tally = {"in_view": {s.key: {int(i): 0 for i in s.ids} for s in sets},
             "identified": {s.key: {int(i): 0 for i in s.ids} for s in sets}, "outside_navigation": outside}
    for r in results.values():
        for i in r.in_view:
            tally["in_view"][r.set_key][i] += 1
        for i in r.identified:
            tally["identified"][r.set_key][i] += 1
    return rows, tally


def _tracking_priors(results: dict[float, FrameResult], objects: dict[str, CpSet], rc: ReferenceConfig
                     ) -> dict[float, dict[str, Prior]]:
    """For each unreferenced frame, the tracking prior of every object referenced within the tracking window (from
    the nearest such frame in time)."""
    anchors = {oid: [(r.t, r.world_from_object) for r in results.values() if r.pose is not None
                     and r.set_key.split("/")[0] == oid] for oid in objects}
    retry = {}
    for t, r in results.items():
        if r.pose is not None:
            continue
        priors = {}
        for oid, refs in anchors.items():
            near = min(refs, key=lambda a: abs(a[0] - t), default=None)
            if near is not None and abs(near[0] - t) <= rc.tracking_window:
                priors[oid] = tracking_prior(near[1], t - near[0], rc)
        if priors:
            retry[t] = priors
    return retry


def _reject_inconsistent(results: dict[float, FrameResult], rc: ReferenceConfig) -> None:
    """A referenced frame whose camera position in the object frame disagrees with where the other referenced
    frames within the tracking window (at least two) put it — their implied object poses applied to this frame's
    navigation, median — by more than prior_k σ (its own σ and the tracking prior's) identified clutter: it is
    unreferenced, to be retried under the tracking prior."""
    done = [r for r in results.values() if r.pose is not None]
    implied = {id(r): np.linalg.inv(r.world_from_object) for r in done}
    bad = []
    for r in done:
        others = [implied[id(o)] for o in done if o is not r and o.set_key.split("/")[0] == r.set_key.split("/")[0]
                  and abs(o.t - r.t) <= rc.tracking_window]
        if len(others) < 2:
            continue
        expected = np.median([(m @ r.world_from_rect)[:3, 3] for m in others], axis=0)
        sigma = np.hypot(r.position_sigma, rc.tracking_sigma + rc.tracking_drift * rc.tracking_window)
        if np.linalg.norm(r.pose.t - expected) > rc.prior_k * sigma:
            bad.append(r)
    for r in bad:
        r.pose, r.object_from_body, r.identified = None, None, {}
        r.reason = "its pose disagrees with the neighbouring referenced frames"


def _row(res: FrameResult, truth: Truth | None, sets: list[CpSet], rect: Rectifier,
         rect_from_body: np.ndarray, cal, rc: ReferenceConfig) -> dict:
    row: dict = {"t": round(res.t, 6), "cp_set": res.set_key, "prior": res.prior, "cps_in_view": res.cps_in_view,
                 "cloud_points": res.cloud_points, "identified": len(res.identified),
                 "cps": " ".join(str(i) for i in sorted(res.identified)), "referenced": int(res.pose is not None),
                 "ambiguous": int(res.ambiguous), "alternatives": "; ".join(res.alternatives), "reason": res.reason}
    s = next((x for x in sets if x.key == res.set_key), None)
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
                    true_pts = _apply(rect_from_body @ np.linalg.inv(world_from_body) @ w_obj, s.points)
                    near = _nearest_other(s.points)
                    index = {int(c): k for k, c in enumerate(s.ids)}
                    row["wrong_identifications"] = int(sum(
                        np.linalg.norm(_pixel(rect, p) - _pixel(rect, true_pts[index[c]])) > WRONG_PIXELS
                        or np.linalg.norm(p - true_pts[index[c]]) > 0.5 * near[index[c]]
                        for c, p in res.identified.items()))
    return {k: (round(float(v), 5) if isinstance(v, (float, np.floating)) else v) for k, v in row.items()}


def _visible_cps(truth: Truth, world_from_body: np.ndarray, sets: list[CpSet], rect: Rectifier, rect_from_body: np.ndarray,
                 cal, rc: ReferenceConfig) -> int:
    """The most CPs of one set truly in view of both cameras and unoccluded (for the referenced-share audit)."""
    world_from_rect = world_from_body @ np.linalg.inv(rect_from_body)
    right_origin = _apply(world_from_rect, np.array([[rect.baseline, 0.0, 0.0]]))[0]
    best = 0
    for s in sets:
        if s.object.id not in truth.world_from_object:
            continue
        world = _apply(truth.world_from_object[s.object.id], s.points)
        cam = _apply(np.linalg.inv(world_from_rect), world)
        ok = _in_view(cam, rect, cal.width, cal.height, rc)
        if ok.any():
            ok[ok] = truth.visible(world_from_rect[:3, 3], world[ok]) & truth.visible(right_origin, world[ok])
        best = max(best, int(ok.sum()))
    return best


def _audit(rows: list[dict], tally: dict, sets: list[CpSet], rc: ReferenceConfig, with_truth: bool) -> dict:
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


def write_refined_model(objects: Path, out: Path, rates: dict[str, dict[str, float | None]], min_rate: float) -> None:
    """The object file with only the CPs identified in at least min_rate of the frames that had them in view
    (paper §3.3); a set left with fewer than 3 keeps its 3 most reliable CPs."""
    import yaml

    data = read_yaml(objects, what="object file", error=ReferencingError)
    for obj in data["objects"]:
        for cps in obj.get("cp_sets") or []:
            rate = rates.get(f"{obj['id']}/{cps['id']}", {})
            score = {n: rate.get(str(int(n))) or 0.0 for n in cps["points"]}
            keep = [n for n in cps["points"] if score[n] >= min_rate]
            if len(keep) < 3:
                keep = sorted(cps["points"], key=lambda n: -score[n])[:3]
            cps["points"] = {n: cps["points"][n] for n in cps["points"] if n in keep}
            cps["detection_rate"] = {n: score[n] for n in cps["points"]}
    write_text(out, yaml.safe_dump(data, sort_keys=False))
