"""One stereo pair referenced: the CP sets in view under their prior, identification in the stereo cloud, the
weighted fit checked against the stereo error model and the prior (ALGORITHMS.md §4)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from scipy.spatial.transform import Rotation
from scipy.stats import chi2

from auvpost.geometry import apply_transform, project_to_camera
from auvpost.referencing.config import Method, ReferenceConfig
from auvpost.referencing.errors import ReferencingError
from auvpost.referencing.identify import identify_clique, identify_exhaustive
from auvpost.referencing.pose import Pose, fit_rigid, skew
from auvpost.referencing.priors import Prior
from auvpost.referencing.sets import CpSet
from auvpost.vision.stereo import Rectifier, StereoCloud

CHI2_CONFIDENCE = 0.999  # a fit whose whitened residuals exceed this χ² quantile contradicts the stereo error model


def in_view(cam_pts: np.ndarray, rect: Rectifier, width: int, height: int, cfg: ReferenceConfig) -> np.ndarray:
    """Which points (rectified left frame) project inside both rectified images, in range."""
    _, _, z, u, v = project_to_camera(cam_pts, np.eye(4), rect.K)
    ur = u - rect.K[0, 0] * rect.baseline / np.where(z > 1e-9, z, 1e-9)
    m = cfg.image_margin
    return (z > 0.3) & (z <= cfg.max_range) & (u >= m) & (ur >= m) & (u < width - m) & (v >= m) & (v < height - m)


def _order_sets(sets: list[CpSet], counts: list[int], rect_from_world: np.ndarray, priors: dict[str, Prior]) -> list[int]:
    """Sets in view, the one nearest to its target first (paper §3): a target's distance from the optical axis; an
    object's union of sets after its single sets (it adds frames where no one set holds enough CPs)."""
    def axis_distance(s: CpSet) -> float:
        if len(s.targets) == 0:
            return np.inf
        p = apply_transform(rect_from_world @ priors[s.object.id].world_from_object, s.targets)
        lateral = np.hypot(p[:, 0], p[:, 1])
        return float(np.min(np.where(p[:, 2] > 0, lateral, np.inf)))
    return sorted([k for k, c in enumerate(counts) if c >= 3],
                  key=lambda k: (sets[k].is_union, axis_distance(sets[k]), -counts[k]))


def _count_in_view(s: CpSet, view: np.ndarray) -> int:
    """CPs of the model in view; a union counts only where two or more of its sets are in view (else it is the one
    set again)."""
    if s.is_union and len({m[0][0] for m, v in zip(s.members, view) if v}) < 2:
        return 0
    return int(view.sum())


@dataclass
class FrameResult:
    t: float
    world_from_rect: np.ndarray  # the left camera (rectified) from the navigation
    set_key: str = ""
    prior: str = ""  # the prior it was referenced under
    cps_in_view: int = 0
    in_view: tuple[int, ...] = ()  # points of set_key's model predicted in view
    cloud_points: int = 0
    identified: dict[int, np.ndarray] = field(default_factory=dict)  # model point → its stereo point (rectified frame)
    appearance: dict[tuple, np.ndarray] = field(default_factory=dict)  # CpSet.point_key → its image patch
    ambiguous: bool = False
    alternatives: list[str] = field(default_factory=list)  # the other equally good assignments (CP numbers)
    reason: str = ""
    pose: Pose | None = None  # object ← rectified left camera
    object_from_body: np.ndarray | None = None
    position_sigma: float = float("nan")  # m, RMS 3-D σ of the referenced vehicle position

    @property
    def object_id(self) -> str:
        """The object of the model it was referenced to ("" when none)."""
        return self.set_key.split("/")[0]

    @property
    def world_from_object(self) -> np.ndarray:
        """The object's pose this frame's referencing implies (navigation ∘ stereo)."""
        return self.world_from_rect @ np.linalg.inv(self.pose.matrix)


def reference_frame(t: float, cloud_of, sets: list[CpSet], priors: dict[str, Prior], rect: Rectifier,
                    world_from_rect: np.ndarray, rect_from_body: np.ndarray, size: tuple[int, int], cfg: ReferenceConfig
                    ) -> FrameResult:
    """One stereo pair: the CP sets in view under their object's prior, the cloud, identification and pose, trying
    the sets nearest to their target first, an object's union of sets last."""
    rect_from_world = np.linalg.inv(world_from_rect)
    sets = [s for s in sets if s.object.id in priors]
    predicted = [apply_transform(rect_from_world @ priors[s.object.id].world_from_object, s.points) for s in sets]
    views = [in_view(p, rect, *size, cfg) for p in predicted]
    order = _order_sets(sets, [_count_in_view(s, v) for s, v in zip(sets, views)], rect_from_world, priors)
    res = FrameResult(t, world_from_rect)
    if not order:
        res.reason = "no CP set in view"
        return res
    cloud = cloud_of()
    for k in order:
        s = sets[k]
        attempt = _identify_set(s, priors[s.object.id], predicted[k], world_from_rect, cloud, cfg)
        attempt.t, attempt.world_from_rect, attempt.cloud_points = t, world_from_rect, len(cloud.points)
        attempt.cps_in_view, attempt.in_view = int(views[k].sum()), tuple(int(i) for i in np.flatnonzero(views[k]))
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


def image_turn(object_from_camera: np.ndarray) -> float:
    """The angle (rad) in the image plane of the object's x axis, or of its y axis less 90° where x runs nearly
    along the optical axis: patches sampled on a grid turned by it are aligned with the object in every view."""
    x, y = object_from_camera.T[:, 0], object_from_camera.T[:, 1]  # the object's axes in the camera frame
    if np.hypot(x[0], x[1]) >= np.hypot(y[0], y[1]):
        return float(np.arctan2(x[1], x[0]))
    return float(np.arctan2(y[1], y[0]) - np.pi / 2)


def _looks_alike(patches: np.ndarray, s: CpSet, appearance: dict[tuple, np.ndarray], min_ncc: float) -> np.ndarray:
    """(M, N): cloud point j may be CP i if it looks like CP i where a nearby frame identified it (NCC of their
    patches); a CP no nearby frame identified may be any point."""
    out = np.ones((len(patches), len(s.points)), bool)
    for i in range(len(s.points)):
        seen = appearance.get(s.point_key(i))
        if seen is not None:
            out[:, i] = patches @ seen >= min_ncc
    return out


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
    rotation = (np.linalg.inv(prior.world_from_object) @ world_from_rect)[:3, :3]  # object ← camera, from the prior
    if prior.appearance is not None:  # only the points some CP's gate admits need their appearance
        near = np.flatnonzero(allowed.any(axis=1))
        patches = cloud.patches(near, image_turn(rotation), cfg.stereo)
        allowed[near] &= _looks_alike(patches, s, prior.appearance, cfg.track_min_ncc)
    cand = np.flatnonzero(allowed.any(axis=1))
    if len(cand) < 3:
        res.reason = "fewer than 3 stereo points near the CPs"
        return res
    pts, cov = cloud.points[cand], cloud.cov[cand]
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
            placed = apply_transform(fit[1].matrix, predicted)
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
    res.alternatives = [" ".join(s.label(i) for i in sorted(d.assignment.values())) for d in distinct[1:]]
    inside = [d for d in distinct if d.gate_ratio <= 1.0]
    if not inside:
        res.reason = "the referenced pose is outside the prior's gate"
        return res
    if len(inside) > 1:
        res.reason = "ambiguous: several assignments agree with the prior"
        return res
    a, pose = inside[0].assignment, inside[0].pose
    res.identified = {int(i): pts[j] for j, i in a.items()}
    js = sorted(a)
    patches = cloud.patches(cand[js], image_turn(pose.R), cfg.stereo)
    res.appearance = {s.point_key(int(a[j])): p for j, p in zip(js, patches)}
    res.pose = pose
    return res
