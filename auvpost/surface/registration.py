"""Scan registration: the sweeps of a 3D scanner, each placed with the navigation at its own time, moved onto each
other. The navigation's error changes between sweeps (a USBL-aided solution wanders by decimetres over minutes),
so a face seen from two views lands twice. One rigid correction per sweep is solved for jointly: point-to-plane
residuals between every pair of overlapping sweeps (robust Cauchy weights, correspondences re-found as the gate
narrows), and the navigation as the prior twice over: each correction near zero (the model stays in the
navigation's frame) and consecutive sweeps' corrections near each other (the navigation's error changes slowly).
Along a direction no overlap constrains (two sweeps of one flat face slide freely along it) the priors keep the
navigation's placement, which pairwise ICP would not; without the second, sweeps that see mostly a gently sloping
seabed slide along it by decimetres on centimetre biases."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import open3d as o3d
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

NAV_SIGMA_M = 0.3  # m: σ of the navigation's error at a sweep (a USBL-aided INS), the prior of each correction
NAV_SIGMA_RAD = np.deg2rad(0.05)  # its heading, pitch and roll error (a fibre-optic-gyro INS: hundredths of a degree)
NAV_STEP_M = 0.005  # m: σ of the change of the navigation's error from one sweep to the next (tuned: docs/model.md)
NAV_STEP_RAD = np.deg2rad(0.01)
GATES = (0.6, 0.45, 0.3, 0.2, 0.15, 0.1, 0.1, 0.1)  # m: correspondence gates, one per iteration (first: past the nav's error)
MIN_OVERLAP = 0.1  # share of a sweep's points within the first gate of another sweep for the pair to be used
SAMPLES_PER_PAIR = 2000  # points of the source sweep per pair and iteration
SAME_FACE = np.cos(np.deg2rad(30.0))  # a correspondence's two normals within 30°: not one face matched to another


@dataclass
class Registration:
    """One correction (world ← world as placed, 4 × 4) per sweep, and what the overlaps held."""

    corrections: list[np.ndarray]
    pairs: int  # pairs of overlapping sweeps
    shift_rms_m: float  # RMS over the sweeps' points of how far the corrections moved them
    residual_m: float  # median |point-to-plane| residual of the last iteration


def register_scans(scans: list[np.ndarray], spacing: float) -> Registration:
    """Corrections for sweeps given as (N_k, 3) world points (thinned to `spacing`); the point-to-plane residual's
    σ is the thinning cube's (a sweep's thinned point is within it of the surface)."""
    centre = np.mean([s.mean(axis=0) for s in scans], axis=0)  # centred: rotations about the data, not the origin
    points, normals = zip(*(_cloud(s - centre, 2.0 * spacing) for s in scans))
    k = len(points)
    rot, trans = [np.eye(3) for _ in range(k)], [np.zeros(3) for _ in range(k)]
    pairs = _overlapping(points, GATES[0])
    sigma = max(spacing, 0.01)
    prior = np.diag([1 / NAV_SIGMA_RAD ** 2] * 3 + [1 / NAV_SIGMA_M ** 2] * 3)
    relative = np.diag([1 / NAV_STEP_RAD ** 2] * 3 + [1 / NAV_STEP_M ** 2] * 3)
    rng = np.random.default_rng(0)
    samples = [rng.choice(len(p), min(len(p), SAMPLES_PER_PAIR), replace=False) for p in points]
    residual = float("nan")
    for gate in GATES:
        placed = [p @ r.T + t for p, r, t in zip(points, rot, trans)]
        turned = [n @ r.T for n, r in zip(normals, rot)]
        trees = [cKDTree(p) for p in placed]
        h = np.zeros((6 * k, 6 * k))
        g = np.zeros(6 * k)
        state = np.hstack([Rotation.from_matrix(np.array(rot)).as_rotvec(), np.array(trans)])  # (k, 6)
        for i in range(k):
            h[6 * i:6 * i + 6, 6 * i:6 * i + 6] += prior
            g[6 * i:6 * i + 6] += prior @ state[i]
        for i in range(k - 1):  # consecutive sweeps: the navigation's error between them is small
            d = state[i] - state[i + 1]
            a, b = slice(6 * i, 6 * i + 6), slice(6 * i + 6, 6 * i + 12)
            h[a, a] += relative
            h[b, b] += relative
            h[a, b] -= relative
            h[b, a] -= relative
            g[a] += relative @ d
            g[b] -= relative @ d
        residuals = []
        for i, j in pairs:
            src = placed[i][samples[i]]
            d, idx = trees[j].query(src, k=1, distance_upper_bound=gate)
            ok = np.isfinite(d)
            ok[ok] = np.abs(np.sum(turned[i][samples[i]][ok] * turned[j][idx[ok]], axis=1)) >= SAME_FACE
            if ok.sum() < 10:
                continue
            p, q, n = src[ok], placed[j][idx[ok]], turned[j][idx[ok]]
            r = np.sum(n * (p - q), axis=1)
            w = 1.0 / (1.0 + (r / (2 * sigma)) ** 2) / sigma ** 2  # Cauchy
            ji = np.hstack([np.cross(p, n), n])  # ∂r/∂(δω_i, δt_i), a small turn of sweep i about the centre
            jj = -np.hstack([np.cross(q, n), n])
            for a, ja in ((i, ji), (j, jj)):
                g[6 * a:6 * a + 6] += ja.T @ (w * r)
                for b, jb in ((i, ji), (j, jj)):
                    h[6 * a:6 * a + 6, 6 * b:6 * b + 6] += (ja * w[:, None]).T @ jb
            residuals.append(np.abs(r))
        step = -np.linalg.solve(h, g)
        for i in range(k):
            turn = Rotation.from_rotvec(step[6 * i:6 * i + 3]).as_matrix()
            rot[i], trans[i] = turn @ rot[i], turn @ trans[i] + step[6 * i + 3:6 * i + 6]
        if residuals:
            residual = float(np.median(np.concatenate(residuals)))
    corrections, moved = [], []
    for r, t, p in zip(rot, trans, points):
        c = np.eye(4)
        c[:3, :3], c[:3, 3] = r, t + centre - r @ centre
        corrections.append(c)
        moved.append(np.sum((p @ r.T + t - p) ** 2, axis=1))
    shift = float(np.sqrt(np.mean(np.concatenate(moved))))
    return Registration(corrections, len(pairs), shift, residual)


def _cloud(points: np.ndarray, voxel: float) -> tuple[np.ndarray, np.ndarray]:
    """(points, unit normals) of a sweep thinned to voxel."""
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points)).voxel_down_sample(voxel)
    cloud.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=2.5 * voxel, max_nn=30))
    return np.asarray(cloud.points), np.asarray(cloud.normals)


def _overlapping(points: tuple[np.ndarray, ...], gate: float) -> list[tuple[int, int]]:
    """Pairs (i, j), i < j, where a share MIN_OVERLAP of either sweep lies within gate of the other."""
    trees = [cKDTree(p) for p in points]
    lo = [p.min(axis=0) - gate for p in points]
    hi = [p.max(axis=0) + gate for p in points]
    pairs = []
    for i in range(len(points)):
        for j in range(i + 1, len(points)):
            if np.any(lo[i] > hi[j]) or np.any(lo[j] > hi[i]):
                continue
            a, b = (points[i], j) if len(points[i]) <= len(points[j]) else (points[j], i)
            d, _ = trees[b].query(a[:: max(1, len(a) // 2000)], k=1, distance_upper_bound=gate)
            if np.mean(np.isfinite(d)) >= MIN_OVERLAP:
                pairs.append((i, j))
    return pairs
