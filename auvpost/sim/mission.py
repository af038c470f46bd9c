"""The vehicle's true motion: a lawnmower survey at altitude, then close photo passes over the objects."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import gaussian_filter1d

from auvpost.geometry import matrix_to_quat
from auvpost.sim.config import SceneKind, SimConfig
from auvpost.sim.scene import Scene

SAMPLE_RATE = 50.0  # Hz of the true trajectory


@dataclass
class Trajectory:
    """True vehicle poses (base_link → map) sampled at SAMPLE_RATE; `phase` marks survey (0) and photo (1)."""

    times: np.ndarray
    positions: np.ndarray
    orientations: np.ndarray
    phase: np.ndarray


def survey_altitude(config: SimConfig) -> float:
    if config.survey_altitude is not None:
        return config.survey_altitude
    return {SceneKind.MANIFOLD: 8.0, SceneKind.FLAT: 7.0, SceneKind.BREAKWATER: 15.0}[config.scene]


def lawnmower(extent: tuple[float, float, float, float], spacing: float, *, along_x: bool = True) -> list[np.ndarray]:
    """Waypoints of a meander covering the rectangle with tracks `spacing` apart."""
    x0, x1, y0, y1 = extent
    if not along_x:
        return [p[::-1] for p in lawnmower((y0, y1, x0, x1), spacing)]
    n = max(2, int(np.ceil((y1 - y0) / spacing)) + 1)
    ys = np.linspace(y0, y1, n)
    pts = []
    for i, y in enumerate(ys):
        xs = (x0, x1) if i % 2 == 0 else (x1, x0)
        pts += [np.array([xs[0], y]), np.array([xs[1], y])]
    return pts


def _resample(points: list[np.ndarray], step: float) -> np.ndarray:
    """Dense points along a polyline, `step` apart."""
    out = [points[0]]
    for a, b in zip(points[:-1], points[1:]):
        n = max(1, int(np.ceil(np.linalg.norm(b - a) / step)))
        out += [a + (b - a) * k / n for k in range(1, n + 1)]
    return np.array(out)


def _photo_waypoints(scene: Scene, config: SimConfig) -> tuple[list[np.ndarray], list[float]]:
    """Passes along each photographed object's long axis at ±1.2 m lateral offsets, and their depth."""
    targets = scene.objects if config.scene is not SceneKind.BREAKWATER else scene.objects[1:2]
    pts, depths = [], []
    for obj in targets:
        v = np.asarray(obj.world_mesh().vertices)
        local = (v - obj.position) @ obj.rotation_matrix()
        half = local[:, 0].max() + 2.5
        top = float(v[:, 2].max())
        for k, off in enumerate((-1.2, 1.2, 0.0)):
            xs = (-half, half) if k % 2 == 0 else (half, -half)
            for x in xs:
                pts.append(obj.to_world(np.array([[x, off, 0.0]]))[0, :2])
                depths.append(top + config.photo_altitude)
    return pts, depths


def build_trajectory(scene: Scene, config: SimConfig, swath_half_deg: float) -> Trajectory:
    """The whole mission at constant speed with rounded turns, terrain following and small roll / pitch."""
    rng = np.random.default_rng(config.seed + 2000)
    alt = survey_altitude(config)
    swath = 2 * alt * np.tan(np.deg2rad(swath_half_deg))
    spacing = 0.55 * swath  # 45 % side overlap
    x0, x1, y0, y1 = scene.extent
    step = config.speed / SAMPLE_RATE
    survey = lawnmower(scene.extent, spacing)
    legs = [survey]
    photo_pts, photo_depths = _photo_waypoints(scene, config) if config.photo_passes else ([], [])
    if photo_pts:
        legs.append(photo_pts)
    path, phase = [], []
    for k, leg in enumerate(legs):
        dense = _resample(leg if not path else [path[-1][-1]] + leg, step)
        path.append(dense)
        phase.append(np.full(len(dense), k))
    if config.duration is not None:  # extend with crossing survey lines until the duration is filled
        need = int(config.duration * SAMPLE_RATE) + 1
        along_x = False
        while sum(len(p) for p in path) < need:
            extra = _resample([path[-1][-1]] + lawnmower(scene.extent, spacing, along_x=along_x), step)
            path.append(extra)
            phase.append(np.zeros(len(extra), int))
            along_x = not along_x
    xy = np.concatenate(path)
    ph = np.concatenate(phase)
    sigma = config.turn_radius / step / 2
    xy = np.stack([gaussian_filter1d(xy[:, i], sigma, mode="nearest") for i in range(2)], axis=1)
    # re-parametrise at constant speed after the smoothing shortened the corners
    seg = np.linalg.norm(np.diff(xy, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    s_new = np.arange(0.0, s[-1], step)
    xy = np.stack([np.interp(s_new, s, xy[:, i]) for i in range(2)], axis=1)
    ph = np.round(np.interp(s_new, s, ph)).astype(int)
    if config.duration is not None:
        n = min(len(xy), int(config.duration * SAMPLE_RATE) + 1)
        xy, ph = xy[:n], ph[:n]
    # depth: terrain following in the survey, constant over the object in the photo passes
    z = np.empty(len(xy))
    coarse = max(1, int(SAMPLE_RATE))
    ground = np.array([scene.top_height(p[0], p[1], 3.0) for p in xy[::coarse]])
    ground = np.interp(np.arange(len(xy)), np.arange(0, len(xy), coarse), ground)
    z[:] = ground + alt
    if photo_depths:
        z[ph == 1] = float(np.mean(photo_depths))
    z = gaussian_filter1d(z, SAMPLE_RATE * 3, mode="nearest")
    t = np.arange(len(xy)) / SAMPLE_RATE
    vel = np.gradient(xy, axis=0) * SAMPLE_RATE
    yaw = np.unwrap(np.arctan2(vel[:, 1], vel[:, 0]))
    yaw_rate = np.gradient(yaw) * SAMPLE_RATE
    phases = rng.uniform(0, 2 * np.pi, 2)
    roll = np.deg2rad(1.5) * np.sin(0.31 * t + phases[0]) + np.clip(yaw_rate * config.speed / 9.81, -0.1, 0.1)
    pitch = np.deg2rad(1.2) * np.sin(0.23 * t + phases[1])
    rot = _rpy_matrix(roll, pitch, yaw)
    return Trajectory(t, np.column_stack([xy, z]), matrix_to_quat(rot), ph)


def _rpy_matrix(roll: np.ndarray, pitch: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll), body FLU → world ENU."""
    cr, sr, cp, sp, cy, sy = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw)
    m = np.empty((len(roll), 3, 3))
    m[:, 0, 0] = cy * cp
    m[:, 0, 1] = cy * sp * sr - sy * cr
    m[:, 0, 2] = cy * sp * cr + sy * sr
    m[:, 1, 0] = sy * cp
    m[:, 1, 1] = sy * sp * sr + cy * cr
    m[:, 1, 2] = sy * sp * cr - cy * sr
    m[:, 2, 0] = -sp
    m[:, 2, 1] = cp * sr
    m[:, 2, 2] = cp * cr
    return m
