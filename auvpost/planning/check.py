"""The independent validator of a mission (`auvpost plan check`): it re-samples the planned motion and checks it
against the map and the vehicle's limits, whatever planner made it."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from shapely import intersects_xy

from auvpost.planning.config import PlanConfig
from auvpost.planning.environment import Environment
from auvpost.planning.mission import Mission

TURN_TOLERANCE = 0.02  # the discrete curvature of a sampled arc overestimates 1/R by well under 1 %
MAX_LISTED = 20


@dataclass
class CheckReport:
    ok: bool
    length_m: float
    min_clearance_m: float
    min_altitude_m: float
    max_depth_m: float
    min_depth_m: float
    min_turn_radius_m: float
    altitude_unverified_m: float  # planned motion over ground the map does not know
    violations: dict[str, int] = field(default_factory=dict)  # kind → number of offending samples
    examples: list[dict] = field(default_factory=list)

    def as_dict(self) -> dict:
        return {k: (round(v, 3) if isinstance(v, float) else v) for k, v in self.__dict__.items()}


def resample(path: np.ndarray, spacing: float) -> np.ndarray:
    """Points along a polyline no more than spacing apart, its vertices included."""
    path = np.asarray(path, float)
    out = [path[:1]]
    for a, b in zip(path[:-1], path[1:]):
        n = int(np.ceil(np.linalg.norm(b - a) / spacing))
        if n >= 1:
            u = np.arange(1, n + 1)[:, None] / n
            out.append(a + u * (b - a))
    return np.concatenate(out)


def turn_radii(path: np.ndarray, baseline: float = 1.0) -> np.ndarray:
    """Horizontal radius of the circle through each vertex and the vertices about `baseline` metres before and after
    it (long enough that millimetre rounding of the coordinates does not matter; exact on a sampled arc);
    vertical-only moves are skipped."""
    xy = np.asarray(path, float)[:, :2]
    keep = np.concatenate([[True], np.hypot(*np.diff(xy, axis=0).T) > 1e-6])
    xy = xy[keep]
    if len(xy) < 3:
        return np.full(0, np.inf)
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
    i = np.arange(len(xy))
    before = np.searchsorted(s, s - baseline, side="right") - 1
    after = np.searchsorted(s, s + baseline, side="left")
    ok = (before >= 0) & (after < len(xy))
    a, b, c = xy[before[ok]], xy[i[ok]], xy[after[ok]]
    ab, bc, ca = (np.hypot(*(b - a).T), np.hypot(*(c - b).T), np.hypot(*(a - c).T))
    cross = np.abs((b - a)[:, 0] * (c - a)[:, 1] - (b - a)[:, 1] * (c - a)[:, 0])  # twice the triangle's area
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(cross > 1e-12 * ab * bc, ab * bc * ca / (2 * cross), np.inf)


def check_mission(mission: Mission, env: Environment, config: PlanConfig) -> CheckReport:
    """Clearance to occupied voxels ≥ safety distance, depth within [min_depth, max_depth], altitude ≥ min_altitude
    where the ground is known, horizontal turn radius ≥ the vehicle's (plan.scan.turn_radius for a scan mission),
    outside every forbidden zone."""
    v = config.vehicle
    path = mission.path()
    spacing = min(config.sample_spacing, max(env.resolution, 0.05))
    pts = resample(path, spacing) if len(path) > 1 else path
    # the true minimum between two samples can be half a spacing below the samples' own clearance
    clearance = env.clearance(pts) - spacing / 2
    depth = -pts[:, 2]
    ground = env.ground_height(pts[:, 0], pts[:, 1])
    altitude = pts[:, 2] - ground
    known = np.isfinite(altitude)
    turn_radius = config.scan.turn_radius if mission.kind == "scan" else v.turn_radius  # the scanning vehicle's own
    radii = turn_radii(path) if turn_radius > 0 else np.full(0, np.inf)
    checks = {
        "clearance": clearance < v.safety_distance,
        "max_depth": depth > v.max_depth,
        "min_depth": depth < v.min_depth,
        "altitude": known & (altitude < v.min_altitude),
        "forbidden_zone": np.zeros(len(pts), bool),
    }
    for zone in env.forbidden:
        checks["forbidden_zone"] |= intersects_xy(zone, pts[:, 0], pts[:, 1])
    violations = {k: int(m.sum()) for k, m in checks.items() if m.any()}
    examples = []
    for kind, mask in checks.items():
        for i in np.flatnonzero(mask)[:MAX_LISTED // len(checks)]:
            value = {"clearance": clearance, "max_depth": depth, "min_depth": depth, "altitude": altitude}.get(kind)
            examples.append({"kind": kind, "position": np.round(pts[i], 2).tolist(),
                             **({"value": round(float(value[i]), 3)} if value is not None else {})})
    tight = radii < turn_radius * (1 - TURN_TOLERANCE)
    if tight.any():
        violations["turn_radius"] = int(tight.sum())
        examples.append({"kind": "turn_radius", "value": round(float(radii.min()), 3)})
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1) if len(pts) > 1 else np.zeros(0)
    unknown_len = float(seg[~known[1:]].sum()) if len(seg) else 0.0
    finite = lambda a, f: float(f(a)) if len(a) else float("nan")  # noqa: E731
    return CheckReport(
        ok=not violations, length_m=float(seg.sum()), min_clearance_m=finite(clearance, np.min),
        min_altitude_m=finite(altitude[known], np.min), max_depth_m=finite(depth, np.max),
        min_depth_m=finite(depth, np.min), min_turn_radius_m=finite(radii, np.min) if len(radii) else float("inf"),
        altitude_unverified_m=unknown_len, violations=violations, examples=examples)
