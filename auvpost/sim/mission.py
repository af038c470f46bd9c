"""The vehicle's true motion: a lawnmower survey at altitude, close photo passes over the objects, and a scan
mission's views flown last (holding station at each while the scanner sweeps)."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum
from pathlib import Path

import numpy as np
from scipy.ndimage import gaussian_filter1d

from auvpost.errors import read_yaml
from auvpost.geometry import matrix_to_quat
from auvpost.sim.config import ScannerSimConfig, SceneKind, SimConfig
from auvpost.sim.errors import SimulationError
from auvpost.sim.scene import Scene

MISSION_FORMAT = "auvpost-mission-1"  # the mission file `auvpost plan` writes (docs/mission.md)

SAMPLE_RATE = 50.0  # Hz of the true trajectory


class Phase(IntEnum):
    """What the vehicle is doing: the lawnmower survey, the photo passes, or flying a scan mission."""

    SURVEY = 0
    PHOTO = 1
    SCAN = 2


@dataclass
class Trajectory:
    """True vehicle poses (base_link → map) sampled at SAMPLE_RATE; `phase` per sample (Phase); `sweeps` the
    start time (s) and window tilt (rad above the horizontal) of each scanner sweep of a scan mission."""

    times: np.ndarray
    positions: np.ndarray
    orientations: np.ndarray
    phase: np.ndarray
    sweeps: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))


@dataclass
class ScanView:
    """One view of a scan mission: the planned motion to it (N, 3) and where the scanner looks from its end."""

    path: np.ndarray
    yaw: float
    pitch: float


def scan_views(path: Path) -> list[ScanView]:
    """The views of a scan mission file (docs/mission.md: elements with action `scan` and a view_direction)."""
    hint = "give the mission.yaml that `auvpost plan scan` wrote"
    data = read_yaml(Path(path), what="the scan mission", error=SimulationError, hint=hint)
    if not isinstance(data, dict) or data.get("format") != MISSION_FORMAT or not isinstance(data.get("elements"), list):
        raise SimulationError(f"{path} is not an auvpost mission ({MISSION_FORMAT})", hint=hint)
    views = []
    for i, item in enumerate(data["elements"]):
        if not isinstance(item, dict) or item.get("action") != "scan":
            continue
        try:
            pts = np.asarray(item["path"], float).reshape(-1, 3)
            d = np.asarray(item["view_direction"], float).reshape(3)
        except (KeyError, TypeError, ValueError) as err:
            raise SimulationError(f"{path}: elements[{i}] has no usable path and view_direction ({err})", hint=hint) from None
        if not len(pts) or not (np.isfinite(pts).all() and np.isfinite(d).all()):
            raise SimulationError(f"{path}: elements[{i}] has an empty or non-finite path", hint=hint)
        views.append(ScanView(pts, float(np.arctan2(d[1], d[0])), float(np.arctan2(d[2], np.hypot(d[0], d[1])))))
    if not views:
        raise SimulationError(f"{path} has no scan views", hint=hint)
    return views


def survey_altitude(config: SimConfig) -> float:
    if config.survey_altitude is not None:
        return config.survey_altitude
    return {SceneKind.MANIFOLD: 8.0, SceneKind.FLAT: 7.0, SceneKind.BREAKWATER: 15.0}[config.scene]


def sidescan_range(config: SimConfig) -> float:
    """m of slant range per side of the simulated side-scan: as configured, else 6 × the survey altitude."""
    return config.sidescan.range if config.sidescan.range is not None else 6.0 * survey_altitude(config)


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
    """The whole mission at constant speed with rounded turns, terrain following and small roll / pitch; a scan
    mission's views after it, each reached along its planned path and held while the scanner sweeps."""
    rng = np.random.default_rng(config.seed + 2000)
    views = scan_views(Path(config.mission)) if config.mission else []
    xyz, ph = _survey_and_photo(scene, config, swath_half_deg, extend=not views)
    if not len(xyz) and not views:
        raise SimulationError("the dive has nothing to fly: no survey, no photo passes and no scan mission",
                              hint="leave the survey or the photo passes on, or give a scan mission (--mission)")
    sweeps = np.zeros((0, 2))
    if views:
        start = xyz[-1] if len(xyz) else views[0].path[0]
        heading = _headings(xyz)[-1] if len(xyz) > 1 else views[0].yaw
        scan_xyz, scan_yaw, sweep_at = _scan_segment(start, heading, views, config.scanner, config.speed / SAMPLE_RATE)
        sweeps = np.column_stack([(len(xyz) + sweep_at[:, 0]) / SAMPLE_RATE, sweep_at[:, 1]])
        yaw = np.unwrap(np.concatenate([_headings(xyz), scan_yaw]) if len(xyz) else scan_yaw)
        xyz, ph = np.vstack([xyz, scan_xyz]) if len(xyz) else scan_xyz, np.concatenate([ph, np.full(len(scan_xyz), Phase.SCAN)])
    else:
        yaw = _headings(xyz)
    if config.duration is not None:
        n = min(len(xyz), int(config.duration * SAMPLE_RATE) + 1)
        xyz, ph, yaw = xyz[:n], ph[:n], yaw[:n]
        sweeps = sweeps[sweeps[:, 0] + config.scanner.sweep_time <= (n - 1) / SAMPLE_RATE]
    t = np.arange(len(xyz)) / SAMPLE_RATE
    moving = np.linalg.norm(np.gradient(xyz[:, :2], axis=0), axis=1) * SAMPLE_RATE
    speed = np.where(ph == Phase.SCAN, moving, config.speed)  # a scan mission hovers at its views
    yaw_rate = np.gradient(yaw) * SAMPLE_RATE
    phases = rng.uniform(0, 2 * np.pi, 2)
    roll = np.deg2rad(1.5) * np.sin(0.31 * t + phases[0]) + np.clip(yaw_rate * speed / 9.81, -0.1, 0.1)
    pitch = np.deg2rad(1.2) * np.sin(0.23 * t + phases[1])
    rot = _rpy_matrix(roll, pitch, yaw)
    return Trajectory(t, xyz, matrix_to_quat(rot), ph, sweeps)


def _headings(xyz: np.ndarray) -> np.ndarray:
    """Unwrapped heading along the motion (rad from x)."""
    vel = np.gradient(xyz[:, :2], axis=0) if len(xyz) > 1 else np.array([[1.0, 0.0]] * len(xyz))
    return np.unwrap(np.arctan2(vel[:, 1], vel[:, 0]))


def _survey_and_photo(scene: Scene, config: SimConfig, swath_half_deg: float, *, extend: bool) -> tuple[np.ndarray, np.ndarray]:
    """(positions (N, 3), phase (N,)) of the survey and the photo passes (either may be off); with a duration and
    extend, crossing survey lines are added until it is filled."""
    alt = survey_altitude(config)
    swath = 2 * alt * np.tan(np.deg2rad(swath_half_deg))
    spacing = 0.55 * swath  # 45 % side overlap
    step = config.speed / SAMPLE_RATE
    legs = [(lawnmower(scene.extent, spacing), Phase.SURVEY)] if config.survey else []
    photo_pts, photo_depths = _photo_waypoints(scene, config) if config.photo_passes else ([], [])
    if photo_pts:
        legs.append((photo_pts, Phase.PHOTO))
    if not legs:
        return np.zeros((0, 3)), np.zeros(0, int)
    path, phase = [], []
    for leg, kind in legs:
        dense = _resample(leg if not path else [path[-1][-1]] + leg, step)
        path.append(dense)
        phase.append(np.full(len(dense), kind))
    if config.duration is not None and extend:  # extend with crossing survey lines until the duration is filled
        need = int(config.duration * SAMPLE_RATE) + 1
        along_x = False
        while sum(len(p) for p in path) < need:
            extra = _resample([path[-1][-1]] + lawnmower(scene.extent, spacing, along_x=along_x), step)
            path.append(extra)
            phase.append(np.full(len(extra), Phase.SURVEY))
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
    # depth: terrain following in the survey, constant over the object in the photo passes
    coarse = max(1, int(SAMPLE_RATE))
    ground = np.array([scene.top_height(p[0], p[1], 3.0) for p in xy[::coarse]])
    z = np.interp(np.arange(len(xy)), np.arange(0, len(xy), coarse), ground) + alt
    if photo_depths:
        z[ph == Phase.PHOTO] = float(np.mean(photo_depths))
    z = gaussian_filter1d(z, SAMPLE_RATE * 3, mode="nearest")
    return np.column_stack([xy, z]), ph


def _scan_segment(start: np.ndarray, heading: float, views: list[ScanView], cfg: ScannerSimConfig,
                  step: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(positions (N, 3), headings (N,), sweeps (K, 2): sample index of each sweep's start and its tilt) of a scan
    mission flown from start: each view's planned path at the survey speed (heading along the motion), then on
    the spot: turn to the view's heading, settle, sweep."""
    pos, yaw, sweeps = [np.asarray(start, float)[None]], [np.array([heading])], []
    turn_step = np.deg2rad(cfg.yaw_rate_deg) / SAMPLE_RATE
    for view in views:
        dense = _resample(list(np.vstack([pos[-1][-1], view.path])), step)[1:]
        if len(dense):
            d = np.diff(np.vstack([pos[-1][-1], dense])[:, :2], axis=0)
            moving = np.linalg.norm(d, axis=1) > 1e-3 * step
            h = np.where(moving, np.arctan2(d[:, 1], d[:, 0]), np.nan)
            h[0] = yaw[-1][-1] if np.isnan(h[0]) else h[0]
            for k in range(1, len(h)):  # a vertical move keeps the heading
                h[k] = h[k - 1] if np.isnan(h[k]) else h[k]
            pos.append(dense)
            yaw.append(h)
        here, h0 = pos[-1][-1], yaw[-1][-1]
        delta = (view.yaw - h0 + np.pi) % (2 * np.pi) - np.pi
        turn = h0 + delta * np.linspace(0, 1, max(1, int(np.ceil(abs(delta) / turn_step))) + 1)[1:]
        hold = int(round((cfg.hold + cfg.sweep_time) * SAMPLE_RATE)) + 1
        still = np.concatenate([turn, np.full(hold, h0 + delta)])
        sweeps.append((sum(len(p) for p in pos) + len(turn) + int(round(cfg.hold * SAMPLE_RATE)), view.pitch))
        pos.append(np.broadcast_to(here, (len(still), 3)))
        yaw.append(still)
    sweep_arr = np.array(sweeps, float).reshape(-1, 2)
    sweep_arr[:, 0] -= 1  # indices from the segment's first sample (the start point is the previous segment's)
    return np.vstack(pos)[1:], np.unwrap(np.concatenate(yaw))[1:], sweep_arr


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
