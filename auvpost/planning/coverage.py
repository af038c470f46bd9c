"""Coverage audit of the dive that was logged: which part of each object's surface the camera saw at a usable range
and angle, by how many views (photogrammetry needs several), and how well the sonar confirmed it; the gaps as
regions, the input of `plan photo` / `plan scan`. The surface is the map's occupied voxels on the object."""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
import open3d as o3d
from scipy import ndimage

from auvpost.io import decode
from auvpost.io.nav import Cameras, camera_poses
from auvpost.io.records import Role
from auvpost.mapping.voxels import VoxelMap, logodds
from auvpost.planning.config import PlanConfig
from auvpost.planning.errors import PlanningError
from auvpost.planning.raycast import dda_axis, dda_start

SURFACE_P = 0.5  # occupied
CONFIRMED_P = 0.9  # several sonar returns
SELF_OCCLUSION = 2.0  # voxels next to a surface point along its ray that do not count as occluders
MIN_GAP_POINTS = 10


@dataclass
class Surface:
    points: np.ndarray  # (N, 3) world centres of the object's surface voxels
    ijk: np.ndarray  # (N, 3) their voxel indices
    normals: np.ndarray  # (N, 3) unit, sign arbitrary
    probability: np.ndarray  # (N,)


@dataclass
class OccupiedVoxels:
    """The map's occupied voxels, read from the map once for every object of an audit."""

    ijk: np.ndarray  # (N, 3) voxel indices
    logodds: np.ndarray  # (N,)
    resolution: float

    @classmethod
    def of(cls, vm: VoxelMap) -> OccupiedVoxels:
        ijk, lo = vm.known_voxels()
        occ = lo > logodds(SURFACE_P)
        return cls(ijk[occ], lo[occ], vm.resolution)

    def centers(self) -> np.ndarray:
        return (self.ijk + 0.5) * self.resolution


def object_surface(occupied: OccupiedVoxels, bbox_min: np.ndarray, bbox_max: np.ndarray, margin: float) -> Surface:
    """Occupied voxels within the object's box (grown by margin horizontally), above its base (no seabed)."""
    c = occupied.centers()
    lo_xy, hi_xy = bbox_min[:2] - margin, bbox_max[:2] + margin
    base = bbox_min[2] + 2 * occupied.resolution
    keep = np.all((c[:, :2] >= lo_xy) & (c[:, :2] <= hi_xy), axis=1) & (c[:, 2] >= base) & (c[:, 2] <= bbox_max[2] + margin)
    pts = c[keep]
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    pcd.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(knn=16))
    return Surface(pts, occupied.ijk[keep], np.asarray(pcd.normals), 1.0 / (1.0 + np.exp(-occupied.logodds[keep])))


def dive_cameras(log) -> Cameras:
    """The left camera's poses at every image of a dive log (logged navigation × the mounting transform from TF)."""
    left, _ = log.calibrations()
    if left is None:
        raise PlanningError(f"{log.path} has no camera calibration", hint="the audit needs the left CameraInfo")
    body_from_camera = log.tf_tree().lookup(log.options.body_frame, left.frame_id)
    times = np.array([decode.stamp(m) for _, _, _, m in log.messages([log.topic_for(Role.STEREO_LEFT)])])
    return camera_poses(log.nav_track(), body_from_camera, times, left)


@dataclass
class Occupancy:
    """A dense occupied / not-occupied grid around the object for occlusion tests."""

    grid: np.ndarray  # bool [i, j, k]
    origin: np.ndarray  # world corner of voxel [0, 0, 0]
    resolution: float

    @classmethod
    def around(cls, occupied: OccupiedVoxels, lo: np.ndarray, hi: np.ndarray) -> Occupancy:
        ijk, res = occupied.ijk, occupied.resolution
        i0 = np.floor(lo / res).astype(np.int64)
        i1 = np.ceil(hi / res).astype(np.int64)
        grid = np.zeros(tuple(i1 - i0 + 1), bool)
        inside = np.all((ijk >= i0) & (ijk <= i1), axis=1)
        sel = ijk[inside] - i0
        grid[sel[:, 0], sel[:, 1], sel[:, 2]] = True
        return cls(grid, i0 * res, res)


@numba.njit(cache=True)
def _clear(grid, origin, res, p, c, skip):
    """True when no occupied voxel lies on the segment p → c beyond `skip` metres from p (3D DDA)."""
    d = c - p
    length = np.sqrt((d * d).sum())
    if length == 0.0:
        return True
    d = d / length
    idx, step, t_max, t_delta = dda_start(p, d, origin, res)
    n = grid.shape
    while True:
        a = dda_axis(t_max)
        t_exit = t_max[a]  # where the ray leaves the current voxel
        if t_exit > skip and 0 <= idx[0] < n[0] and 0 <= idx[1] < n[1] and 0 <= idx[2] < n[2]:
            if grid[idx[0], idx[1], idx[2]]:
                return False
        if t_exit >= length:
            return True
        idx[a] += step[a]
        t_max[a] += t_delta[a]


@numba.njit(cache=True)
def _views(points, normals, rotations, centres, K, width, height, rmin, rmax, cos_inc, grid, origin, res, skip):
    n, m = points.shape[0], centres.shape[0]
    counts = np.zeros(n, np.int64)
    for j in range(m):
        r, c = rotations[j], centres[j]
        for i in range(n):
            v = points[i] - c
            dist = np.sqrt((v * v).sum())
            if dist < rmin or dist > rmax:
                continue
            x = r[0, 0] * v[0] + r[1, 0] * v[1] + r[2, 0] * v[2]
            y = r[0, 1] * v[0] + r[1, 1] * v[1] + r[2, 1] * v[2]
            z = r[0, 2] * v[0] + r[1, 2] * v[1] + r[2, 2] * v[2]
            if z <= 0:
                continue
            u = K[0, 0] * x / z + K[0, 2]
            w = K[1, 1] * y / z + K[1, 2]
            if u < 0 or u >= width or w < 0 or w >= height:
                continue
            if abs((normals[i] * v).sum()) / dist < cos_inc:
                continue
            if _clear(grid, origin, res, points[i], c, skip):
                counts[i] += 1
    return counts


def view_counts(surface: Surface, cams: Cameras, occupancy: Occupancy, config: PlanConfig) -> np.ndarray:
    """Number of images that see each surface point unoccluded, at usable range and angle."""
    s = config.sensors
    if len(cams.centres) == 0 or len(surface.points) == 0:
        return np.zeros(len(surface.points), np.int64)
    return _views(surface.points, surface.normals, np.ascontiguousarray(cams.rotations), cams.centres, cams.K,
                  cams.width, cams.height, s.camera_min_range, s.camera_max_range,
                  np.cos(np.deg2rad(s.camera_max_incidence_deg)), occupancy.grid, occupancy.origin,
                  occupancy.resolution, SELF_OCCLUSION * occupancy.resolution)


def gap_regions(surface: Surface, covered: np.ndarray, resolution: float) -> list[dict]:
    """Connected groups (26-neighbourhood) of surface voxels not covered, largest first."""
    miss = surface.ijk[~covered]
    if len(miss) == 0:
        return []
    lo = miss.min(axis=0)
    grid = np.zeros(tuple(miss.max(axis=0) - lo + 1), bool)
    grid[tuple((miss - lo).T)] = True
    labels, n = ndimage.label(grid, structure=np.ones((3, 3, 3)))
    lab = labels[tuple((miss - lo).T)]
    pts = surface.points[~covered]
    out = []
    for k in range(1, n + 1):
        sel = pts[lab == k]
        if len(sel) < MIN_GAP_POINTS:
            continue
        out.append({"points": int(len(sel)), "area_m2": round(len(sel) * resolution ** 2, 3),
                    "centroid": sel.mean(axis=0).round(3).tolist(),
                    "bbox_min": (sel.min(axis=0) - resolution / 2).round(3).tolist(),
                    "bbox_max": (sel.max(axis=0) + resolution / 2).round(3).tolist()})
    out.sort(key=lambda g: -g["points"])
    for i, g in enumerate(out):
        g["id"] = f"gap_{i + 1}"
    return out


def audit_object(occupied: OccupiedVoxels, cams: Cameras, bbox_min: np.ndarray, bbox_max: np.ndarray,
                 config: PlanConfig) -> tuple[dict, Surface, np.ndarray]:
    """(statistics, surface, view count per surface point) of one object."""
    ac = config.audit
    res = occupied.resolution
    surface = object_surface(occupied, bbox_min, bbox_max, ac.margin)
    reach = config.sensors.camera_max_range
    lo = np.minimum(bbox_min - ac.margin, bbox_min - reach)
    hi = np.maximum(bbox_max + ac.margin, bbox_max + reach)
    counts = view_counts(surface, cams, Occupancy.around(occupied, lo, hi), config)
    enough = counts >= ac.min_views
    gaps = gap_regions(surface, enough, res)
    n = max(len(counts), 1)
    stats = {
        "surface_points": int(len(counts)), "surface_area_m2": round(len(counts) * res ** 2, 2),
        "images": int(len(cams.centres)),
        "camera_seen": round(float((counts >= 1).sum() / n), 4),
        "camera_seen_min_views": round(float(enough.sum() / n), 4), "min_views": ac.min_views,
        "views_median": float(np.median(counts)) if len(counts) else 0.0,
        "sonar_confirmed": round(float((surface.probability >= CONFIRMED_P).sum() / n), 4),
        "gaps": gaps,
    }
    return stats, surface, counts
