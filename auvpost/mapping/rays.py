"""Sonar pings → world-frame rays (ALGORITHMS.md eq. 1), each beam with the pose at its own return time."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field

import numba
import numpy as np

from auvpost.geometry import transform_matrix
from auvpost.io.nav import GapPolicy, NavTrack
from auvpost.io.records import Role, SonarPing
from auvpost.mapping.config import Aperture, MapConfig
from auvpost.mapping.errors import MappingError


@dataclass
class RayBatch:
    """Rays of several pings: origins and ends in the world frame, hit flags, and per-ping offsets."""

    origins: np.ndarray
    ends: np.ndarray
    hits: np.ndarray
    scan_starts: np.ndarray


@dataclass
class RayStats:
    pings: int = 0
    beams: int = 0
    hits: int = 0
    cleared: int = 0  # beams with no return within max range that clear free space
    invalid: int = 0  # NaN, flagged or out-of-limit beams: no information
    beyond_max_range: int = 0
    no_navigation: int = 0  # beams at times the navigation does not cover (gap policy "skip")
    first_t: float = field(default=float("inf"))
    last_t: float = field(default=float("-inf"))


class PoseSource:
    """World pose of the sonar frame at beam times: navigation × mounting transform, or a fixed pose
    (world ← sensor, 4 × 4)."""

    def __init__(self, *, track: NavTrack | None = None, body_from_sensor: np.ndarray | None = None,
                 fixed: np.ndarray | None = None) -> None:
        self.track = track
        self.body_from_sensor = body_from_sensor if body_from_sensor is not None else np.eye(4)
        self.static = fixed

    def rays(self, t: np.ndarray, directions: np.ndarray, lengths: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """World rays of beams leaving the sensor at times t along sensor-frame unit directions (N, 3) for lengths
        (N,): (origins (N, 3), ends (N, 3), covered (N,)); rows the navigation does not cover are NaN."""
        if self.static is not None:
            rot, origin = self.static[:3, :3], self.static[:3, 3]
            return np.broadcast_to(origin, directions.shape), origin + (directions @ rot.T) * lengths[:, None], np.ones(len(t), bool)
        pos, quat, ok = self.track.interpolate(t, policy=GapPolicy.SKIP)
        r_bs, t_bs = self.body_from_sensor[:3, :3], self.body_from_sensor[:3, 3]
        origins, ends = _world_rays(pos, quat, np.ascontiguousarray(t_bs), np.ascontiguousarray(directions @ r_bs.T),
                                    np.ascontiguousarray(lengths, float))
        return origins, ends, ok


@numba.njit(cache=True, nogil=True)
def _world_rays(pos, quat, t_bs, body_directions, lengths):
    """Origins pos + R(q) t_bs and ends origin + R(q) d lengths of body-frame directions d, with R(q) the world ←
    body rotation of each unit (x, y, z, w) quaternion (geometry.quat_to_matrix's formula, inlined): one pass with
    no (N, 3, 3) matrices, 0.02 s for the 10-minute survey's rays against 0.36 s through quat_to_matrix."""
    n = len(pos)
    origins = np.empty((n, 3))
    ends = np.empty((n, 3))
    for k in range(n):
        x, y, z, w = quat[k, 0], quat[k, 1], quat[k, 2], quat[k, 3]
        m = ((1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)),
             (2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)),
             (2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)))
        for i in range(3):
            row = m[i]
            origins[k, i] = pos[k, i] + row[0] * t_bs[0] + row[1] * t_bs[1] + row[2] * t_bs[2]
            d = row[0] * body_directions[k, 0] + row[1] * body_directions[k, 1] + row[2] * body_directions[k, 2]
            ends[k, i] = origins[k, i] + d * lengths[k]
    return origins, ends


def across_aperture(ping: SonarPing, elevations: np.ndarray) -> SonarPing:
    """The ping with each beam turned to each of the elevations (rad) across its vertical aperture, keeping its
    range: normal to the beams' fan plane, positive towards the sensor's +z (a lone beam: towards +z)."""
    d = ping.directions
    normal = np.array([0.0, 0.0, 1.0])
    if len(d) > 2:
        normal = np.linalg.svd(d, full_matrices=False)[2][-1]
        normal = normal if normal[2] >= 0 else -normal
    across = normal[None, :] - (d @ normal)[:, None] * d
    length = np.linalg.norm(across, axis=1, keepdims=True)
    across = np.where(length > 1e-9, across / np.maximum(length, 1e-12), [1.0, 0.0, 0.0])
    e = np.asarray(elevations, float)
    dirs = (np.cos(e)[None, :, None] * d[:, None, :] + np.sin(e)[None, :, None] * across[:, None, :]).reshape(-1, 3)
    rep = lambda a: np.repeat(a, len(e))  # noqa: E731
    return SonarPing(ping.t, ping.frame_id, dirs, rep(ping.ranges), rep(ping.intensities), rep(ping.valid),
                     rep(ping.angles), rep(ping.time_offsets), ping.max_range, ping.profiles, ping.aperture)


def aperture_elevations(config: MapConfig, ping: SonarPing) -> np.ndarray | None:
    """Elevations (rad) across a profile beam's vertical aperture at which config.aperture puts its return (None:
    on its axis); the aperture's width is the message's where it gives one."""
    if config.aperture is Aperture.CENTRE or not ping.profiles:
        return None
    half = (ping.aperture if np.isfinite(ping.aperture) else np.deg2rad(config.vertical_aperture_deg)) / 2
    return np.array([-half]) if config.aperture is Aperture.LOWER_EDGE else np.linspace(-half, half, config.aperture_rays)


def ping_rays(pings: list[SonarPing], poses: PoseSource, config: MapConfig, stats: RayStats) -> RayBatch:
    """Rays of a batch of pings; every beam uses the pose at stamp + its time offset (one pose lookup for the whole
    batch). Beams from intensity profiles are placed across their vertical aperture as config.aperture says."""
    if not pings:
        return RayBatch(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0, bool), np.zeros(1, np.int64))
    placed = []
    for ping in pings:
        elevations = aperture_elevations(config, ping)
        placed.append(ping if elevations is None else across_aperture(ping, elevations))
    stats.pings += len(pings)
    stats.beams += sum(p.beam_count for p in pings)
    stats.first_t = min(stats.first_t, min(p.t for p in pings))
    stats.last_t = max(stats.last_t, max(p.t for p in pings))
    counts = np.array([p.beam_count for p in placed])
    per_beam = lambda values: np.repeat(np.asarray(values, float), counts)  # noqa: E731
    max_range = per_beam([p.max_range for p in placed])
    limit = max_range if config.max_range is None else np.full(len(max_range), float(config.max_range))
    r = np.concatenate([p.ranges for p in placed])
    valid = np.concatenate([p.valid for p in placed])
    nothing = np.isposinf(r)  # a profile with no return: the beam saw nothing out to its range
    with np.errstate(invalid="ignore"):
        beyond = (valid & (r > limit)) | nothing
    hit = valid & ~beyond
    use = (hit | beyond) if config.clear_beyond_max_range else hit
    stats.beyond_max_range += int(beyond.sum())
    stats.invalid += int((~valid & ~nothing).sum())
    t = (per_beam([p.t for p in placed]) + np.concatenate([p.time_offsets for p in placed]))[use]
    lengths = np.where(hit, r, np.minimum(limit, max_range))[use]  # a cleared beam: out to where it saw nothing
    org, ends, ok = poses.rays(t, np.concatenate([p.directions for p in placed])[use], lengths)
    stats.no_navigation += int((~ok).sum())
    sel = np.flatnonzero(use)[ok]
    hit_ok = hit[sel]
    stats.hits += int(hit_ok.sum())
    stats.cleared += int((~hit_ok).sum())
    org, ends = org[ok], ends[ok]
    ping_of = np.repeat(np.arange(len(placed)), counts)[sel]
    starts = np.concatenate([[0], np.cumsum(np.bincount(ping_of, minlength=len(placed)))])
    return RayBatch(org, ends, hit_ok, starts)


def sonar_poses(log, config: MapConfig, *, track: NavTrack | None, body_frame: str) -> tuple[PoseSource, str]:
    """Where the sonar is at every beam time, and the name of that world frame: the navigation track with the
    sonar's mount from TF; else config.static_pose; else the fixed pose at which TF places the sonar's frame (a
    head on a tank's or a tripod's mount, logged on /tf_static)."""
    first = next(log.sonar(), None)
    if first is None:
        raise MappingError(f"the sonar topic of {log.path} has no messages", hint="name another with --sonar-topic")
    if track is not None:
        return PoseSource(track=track, body_from_sensor=log.tf_tree().lookup(body_frame, first.frame_id)), track.frame or "map"
    if config.static_pose is not None:
        pose = np.asarray(config.static_pose, float)
        return PoseSource(fixed=transform_matrix(pose[:3], pose[3:7])), "static"
    root, world_from_sensor = log.tf_tree().place(first.frame_id)
    if root == first.frame_id.lstrip("/"):
        raise MappingError(f"{log.path} has no navigation topic, and its TF does not place the sonar frame "
                           f"'{first.frame_id}' in a world frame",
                           hint="name the navigation with --nav-topic, give the fixed pose with --static-pose, "
                                "or log the sonar's mount on /tf_static")
    return PoseSource(fixed=world_from_sensor), root


def log_poses(log, config: MapConfig) -> tuple[PoseSource, str]:
    """sonar_poses of an open log: with its navigation track where it has one (and no fixed pose is configured);
    a world frame named *_ned is reported as its ENU twin (the records are ENU)."""
    navigated = config.static_pose is None and log.topic_for(Role.NAVIGATION, required=False) is not None
    poses, frame = sonar_poses(log, config, track=log.nav_track() if navigated else None, body_frame=log.options.body_frame)
    return poses, frame[:-4] + "_enu" if frame.endswith("_ned") else frame


def sonar_pings(log) -> int:
    """The pings of the log's sonar topic (for a progress bar)."""
    topic = log.options.topics.sonar or log.topic_for(Role.SONAR)
    return sum(t.count for t in log.topics() if t.name == topic)


def dive_rays(log, config: MapConfig, stats: RayStats, poses: PoseSource, *,
              batch_size: int = 32) -> Iterator[tuple[int, RayBatch]]:
    """(pings in the batch, their rays) for every sonar ping of an open DiveLog, placed by poses."""
    for batch in batched(log.sonar(), batch_size):
        yield len(batch), ping_rays(batch, poses, config, stats)


def batched(pings: Iterator[SonarPing], size: int) -> Iterator[list[SonarPing]]:
    batch: list[SonarPing] = []
    for p in pings:
        batch.append(p)
        if len(batch) == size:
            yield batch
            batch = []
    if batch:
        yield batch
