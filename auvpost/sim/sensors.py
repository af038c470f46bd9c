"""Simulated sensors, all by CPU ray casting on the scene (Open3D RaycastingScene): MBES and stereo camera."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import open3d as o3d

from auvpost.geometry import quat_to_matrix
from auvpost.io.records import CameraCalibration
from auvpost.sim.config import CameraConfig, CameraRig, MbesConfig
from auvpost.sim.scene import Scene
from auvpost.sim.texture import albedo

SOUND_SPEED = 1500.0  # m/s
MIN_FOOTPRINT_COS = 0.25  # grazing views: the footprint's stretch is capped at 4 ×


class RayScene:
    """The scene prepared for ray casting, with the material of every geometry."""

    def __init__(self, scene: Scene) -> None:
        self.rc = o3d.t.geometry.RaycastingScene()
        self.material: dict[int, int] = {}
        for mesh, material in scene.parts():
            gid = self.rc.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(mesh))
            self.material[gid] = material
        lut = np.zeros(max(self.material) + 2, np.int64)
        for gid, mat in self.material.items():
            lut[gid] = mat
        self._lut = lut
        self.seed = scene.seed

    def cast(self, origins: np.ndarray, dirs: np.ndarray) -> dict[str, np.ndarray]:
        rays = np.concatenate([np.broadcast_to(origins, dirs.shape), dirs], axis=1).astype(np.float32)
        ans = self.rc.cast_rays(o3d.core.Tensor(rays))
        t = ans["t_hit"].numpy().astype(np.float64)
        gid = ans["geometry_ids"].numpy().astype(np.int64)
        hit = np.isfinite(t)
        mat = np.full(len(t), -1, np.int64)
        mat[hit] = self._lut[np.minimum(gid[hit], len(self._lut) - 1)]
        return {"t": t, "hit": hit, "normal": ans["primitive_normals"].numpy().astype(np.float64), "material": mat}


# ---- MBES ------------------------------------------------------------------------------------------------------

# The sonar frame follows marine_acoustic_msgs ≥ 1.1 (boresight +z, fan in the y–z plane); mounted looking down,
# it is rotated 180° about x from base_link: sonar z → body −z, sonar y → body −y.
MBES_MOUNT_QUAT = np.array([1.0, 0.0, 0.0, 0.0])


def mbes_angles(cfg: MbesConfig) -> np.ndarray:
    half = np.deg2rad(cfg.swath_deg / 2)
    return np.linspace(-half, half, cfg.beams)


def mbes_directions(angles: np.ndarray) -> np.ndarray:
    """Beam unit vectors in the sonar frame (z boresight, tx angle 0)."""
    return np.stack([np.zeros_like(angles), np.sin(angles), np.cos(angles)], axis=1)


@dataclass
class MbesPing:
    t: float
    ranges: np.ndarray  # measured, NaN for no detection
    true_ranges: np.ndarray
    flagged: np.ndarray  # bool: DETECT_BAD_SONAR
    intensities: np.ndarray
    twtt: np.ndarray


def simulate_ping(rays: RayScene, cfg: MbesConfig, t: float, pose_at, rng: np.random.Generator) -> MbesPing:
    """One ping. Ranges are measured from the pose at each beam's reception time (t + two-way travel time),
    which is the pose a mapper must use; two casts make that exact."""
    angles = mbes_angles(cfg)
    d_s = mbes_directions(angles)
    r_bs = quat_to_matrix(MBES_MOUNT_QUAT)
    mount = np.asarray(cfg.mount_xyz, float)

    def cast_at(times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        pos, quat = pose_at(times)
        r_wb = quat_to_matrix(quat)
        origin = pos + np.einsum("nij,j->ni", r_wb, mount)
        dirs = np.einsum("nij,jk,nk->ni", r_wb, r_bs, d_s)
        res = rays.cast(origin, dirs)
        cos_inc = np.abs(np.sum(res["normal"] * dirs, axis=1))
        return res["t"], cos_inc

    r0, _ = cast_at(np.full(len(angles), t))
    twtt0 = np.where(np.isfinite(r0), 2 * r0 / SOUND_SPEED, 0.0)
    r_true, cos_inc = cast_at(t + twtt0)
    r_true = np.where(r_true <= cfg.max_range, r_true, np.inf)
    sigma = cfg.range_noise + cfg.range_noise_rel * np.nan_to_num(r_true, posinf=0.0)
    measured = r_true + rng.normal(0.0, 1.0, len(angles)) * sigma
    dropout = rng.random(len(angles)) < cfg.dropout
    flagged = rng.random(len(angles)) < cfg.flagged
    measured = np.where(flagged, measured * rng.uniform(0.3, 1.6, len(angles)), measured)
    measured = np.where(dropout | ~np.isfinite(r_true), np.nan, measured)
    flagged |= dropout
    inten = np.where(np.isfinite(measured), 40 + 160 * np.nan_to_num(cos_inc) + rng.normal(0, 5, len(angles)), 0.0)
    twtt = 2 * measured / SOUND_SPEED
    return MbesPing(t, measured, r_true, flagged, inten, twtt)


# ---- stereo camera ---------------------------------------------------------------------------------------------

# Optical frame (x right, y down, z forward) looking down, tilted forward by tilt_deg, in base_link (FLU).
def camera_mount_rotation(tilt_deg: float) -> np.ndarray:
    """R_base←optical for a camera looking down with its image top towards the bow, tilted forward."""
    down = np.array([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])  # z → −z_body, y → −x_body
    a = -np.deg2rad(tilt_deg)  # negative pitch about y swings the downward axis towards the bow
    pitch = np.array([[np.cos(a), 0.0, np.sin(a)], [0.0, 1.0, 0.0], [-np.sin(a), 0.0, np.cos(a)]])  # tilt about body y
    return pitch @ down


def calibrations(cfg: CameraConfig) -> tuple[CameraCalibration, CameraCalibration]:
    """Left and right calibrations of the (parallel) rig; rectification is the identity, P carries the baseline."""
    f = (cfg.width / 2) / np.tan(np.deg2rad(cfg.hfov_deg) / 2)
    K = np.array([[f, 0, cfg.width / 2], [0, f, cfg.height / 2], [0, 0, 1.0]])
    D = np.array([cfg.k1, cfg.k2, 0.0, 0.0, 0.0])
    P_left = np.hstack([K, np.zeros((3, 1))])
    P_right = P_left.copy()
    P_right[0, 3] = -f * cfg.baseline
    mk = lambda P, frame: CameraCalibration(cfg.width, cfg.height, K, D, np.eye(3), P, "plumb_bob", frame)  # noqa: E731
    if cfg.rig is CameraRig.MONO:
        return mk(P_left, "camera_optical"), mk(P_right, "camera_right_optical")
    return mk(P_left, "camera_left_optical"), mk(P_right, "camera_right_optical")


class StereoRenderer:
    """Renders the left and right images of the rig with strobe lighting, attenuation and backscatter."""

    def __init__(self, rays: RayScene, cfg: CameraConfig) -> None:
        self.rays = rays
        self.cfg = cfg
        self.left_cal, self.right_cal = calibrations(cfg)
        u, v = np.meshgrid(np.arange(cfg.width, dtype=np.float64), np.arange(cfg.height, dtype=np.float64))
        self.dirs = self._directions(np.stack([u.ravel(), v.ravel()], axis=1))  # optical frame, per pixel centre
        self.r_bc = camera_mount_rotation(cfg.tilt_deg)
        self.left_mount = np.asarray(cfg.mount_xyz, float)
        self.right_mount = self.left_mount + self.r_bc @ np.array([cfg.baseline, 0.0, 0.0])

    def camera_pose(self, position: np.ndarray, quat: np.ndarray, side: str) -> tuple[np.ndarray, np.ndarray]:
        """(R_world←optical, optical origin in world) of one camera at a vehicle pose."""
        r_wb = quat_to_matrix(quat)
        mount = self.left_mount if side == "left" else self.right_mount
        return r_wb @ self.r_bc, position + r_wb @ mount

    def _directions(self, pixels: np.ndarray) -> np.ndarray:
        """Unit viewing rays (optical frame) through pixel positions (N, 2) of the distorted image."""
        norm = cv2.undistortPoints(pixels.reshape(-1, 1, 2), self.left_cal.K, self.left_cal.D).reshape(-1, 2)
        d = np.column_stack([norm, np.ones(len(norm))])
        return d / np.linalg.norm(d, axis=1, keepdims=True)

    def _shade(self, origin: np.ndarray, dirs: np.ndarray, quat: np.ndarray) -> tuple[np.ndarray, dict]:
        """Colour (N, 3, before sensor noise) seen along world rays, and the cast's hits."""
        cfg = self.cfg
        res = self.rays.cast(origin, dirs)
        hit = res["hit"]
        dist = np.where(hit, res["t"], 0.0)
        pts = origin + dirs[hit] * dist[hit, None]
        n = res["normal"][hit]
        cos_incidence = np.sum(n * dirs[hit], axis=1)
        n[cos_incidence > 0] *= -1
        # a pixel's footprint on the surface: its angular size times range, stretched by the incidence
        footprint = dist[hit] / self.left_cal.K[0, 0] / np.maximum(np.abs(cos_incidence), MIN_FOOTPRINT_COS)
        col = np.zeros((len(dirs), 3))
        col[hit] = albedo(pts, res["material"][hit], self.rays.seed, footprint)
        strobe = origin + quat_to_matrix(quat) @ np.array([0.0, 0.0, 0.3])
        to_light = strobe - pts
        d_light = np.linalg.norm(to_light, axis=1)
        lambert = np.clip(np.sum(n * to_light, axis=1) / d_light, 0.0, 1.0)
        irradiance = cfg.strobe_power * lambert * np.minimum((3.0 / d_light) ** 2, 4.0) + 0.12
        col[hit] *= irradiance[:, None]
        beta = np.asarray(cfg.attenuation)[None, :]
        b_inf = np.asarray(cfg.backscatter)[None, :]
        trans = np.where(hit[:, None], np.exp(-beta * dist[:, None]), 0.0)
        return 255.0 * col * trans + b_inf * (1.0 - trans), res

    def _edges(self, res: dict) -> np.ndarray:
        """Pixels on a silhouette or a crease (hit, material, depth or normal changes to a neighbour)."""
        cfg = self.cfg
        shape = (cfg.height, cfg.width)
        t = np.where(res["hit"], res["t"], 1e6).reshape(shape)
        mat = res["material"].reshape(shape)
        nrm = res["normal"].reshape(shape + (3,))
        edge = np.zeros(shape, bool)
        for axis in (0, 1):
            a = [slice(None)] * 2
            b = [slice(None)] * 2
            a[axis], b[axis] = slice(1, None), slice(None, -1)
            a, b = tuple(a), tuple(b)
            jump = ((mat[a] != mat[b]) | (np.abs(t[a] - t[b]) > 0.02 * np.minimum(t[a], t[b]))
                    | (np.sum(nrm[a] * nrm[b], axis=-1) < 0.95))
            edge[a] |= jump
            edge[b] |= jump
        return edge.ravel()

    def render(self, position: np.ndarray, quat: np.ndarray, side: str, rng: np.random.Generator) -> np.ndarray:
        """One image. Pixels on edges are the mean of supersample² rays over the pixel's area (a sensor integrates
        its pixel), so silhouettes and corners are anti-aliased with the sub-pixel position a real image has."""
        cfg = self.cfg
        r_wc, origin = self.camera_pose(position, quat, side)
        img, res = self._shade(origin, self.dirs @ r_wc.T, quat)
        k = int(cfg.supersample)
        if k > 1:
            edge = np.flatnonzero(self._edges(res))
            offsets = (np.arange(k) + 0.5) / k - 0.5
            du, dv = (g.ravel() for g in np.meshgrid(offsets, offsets))
            u, v = edge % cfg.width, edge // cfg.width
            sub = np.column_stack([(u[:, None] + du[None]).ravel(), (v[:, None] + dv[None]).ravel()])
            sub_col, _ = self._shade(origin, self._directions(sub) @ r_wc.T, quat)
            img[edge] = sub_col.reshape(len(edge), k * k, 3).mean(axis=1)
        img += rng.normal(0.0, cfg.noise, img.shape)
        return np.clip(img, 0, 255).astype(np.uint8).reshape(cfg.height, cfg.width, 3)

    def project(self, world_pts: np.ndarray, position: np.ndarray, quat: np.ndarray, side: str) -> tuple[np.ndarray, np.ndarray]:
        """Pixel coordinates (N, 2) of world points in one camera (with distortion) and their depth (N,)."""
        r_wc, origin = self.camera_pose(position, quat, side)
        cam = (np.asarray(world_pts, float) - origin) @ r_wc
        px, _ = cv2.projectPoints(cam.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), self.left_cal.K, self.left_cal.D)
        return px.reshape(-1, 2), cam[:, 2]
