"""Sonar pings → world-frame rays (ALGORITHMS.md eq. 1), each beam with the pose at its own return time."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np

from auvpost.geometry import quat_to_matrix, transform_matrix
from auvpost.io.nav import GapPolicy, NavTrack
from auvpost.io.records import SonarPing
from auvpost.mapping.config import MapConfig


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
    """World pose of the sonar frame at beam times: navigation × mounting transform, or a fixed pose."""

    def __init__(self, *, track: NavTrack | None, body_from_sensor: np.ndarray | None = None,
                 static_pose: list[float] | None = None) -> None:
        self.track = track
        self.body_from_sensor = body_from_sensor if body_from_sensor is not None else np.eye(4)
        self.static = None if static_pose is None else transform_matrix(np.asarray(static_pose[:3]), np.asarray(static_pose[3:7]))

    def at(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(R_world←sensor (N, 3, 3), sensor origin (N, 3), covered (N,))."""
        if self.static is not None:
            n = len(t)
            return np.broadcast_to(self.static[:3, :3], (n, 3, 3)), np.broadcast_to(self.static[:3, 3], (n, 3)), np.ones(n, bool)
        pos, quat, ok = self.track.interpolate(t, policy=GapPolicy.SKIP)
        r_wb = quat_to_matrix(np.where(ok[:, None], quat, [0, 0, 0, 1.0]))
        r_bs, t_bs = self.body_from_sensor[:3, :3], self.body_from_sensor[:3, 3]
        return r_wb @ r_bs, pos + r_wb @ t_bs, ok


def ping_rays(pings: list[SonarPing], poses: PoseSource, config: MapConfig, stats: RayStats) -> RayBatch:
    """Rays of a batch of pings; every beam uses the pose at stamp + its time offset."""
    origins, ends, hits, starts = [], [], [], [0]
    for ping in pings:
        stats.pings += 1
        stats.beams += ping.beam_count
        stats.first_t = min(stats.first_t, ping.t)
        stats.last_t = max(stats.last_t, ping.t)
        r = ping.ranges
        nothing = np.isposinf(r)  # a profile with no return: the beam saw nothing out to its range
        with np.errstate(invalid="ignore"):
            beyond = (ping.valid & (r > config.max_range)) | nothing
        hit = ping.valid & ~beyond
        clear = beyond if config.clear_beyond_max_range else np.zeros_like(beyond)
        use = hit | clear
        stats.beyond_max_range += int(beyond.sum())
        stats.invalid += int((~ping.valid & ~nothing).sum())
        if not use.any():
            starts.append(starts[-1])
            continue
        t = ping.t + ping.time_offsets[use]
        rot, org, ok = poses.at(t)
        stats.no_navigation += int((~ok).sum())
        dist = np.where(hit[use], r[use], min(config.max_range, ping.max_range))[ok]
        d_world = np.einsum("nij,nj->ni", rot[ok], ping.directions[use][ok])
        origins.append(org[ok])
        ends.append(org[ok] + d_world * dist[:, None])
        h = hit[use][ok]
        hits.append(h)
        stats.hits += int(h.sum())
        stats.cleared += int((~h).sum())
        starts.append(starts[-1] + int(ok.sum()))
    if origins:
        return RayBatch(np.concatenate(origins), np.concatenate(ends), np.concatenate(hits), np.array(starts))
    return RayBatch(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0, bool), np.array(starts))


def dive_rays(log, config: MapConfig, stats: RayStats, *, track: NavTrack | None, body_frame: str,
              batch_size: int = 32) -> Iterator[tuple[int, RayBatch]]:
    """(pings in the batch, their rays) for every sonar ping of an open DiveLog: poses from the navigation track
    and the sonar's mount in the TF tree, or from config.static_pose when track is None."""
    poses: PoseSource | None = None
    for batch in batched(log.sonar(), batch_size):
        if poses is None:
            if track is None:
                poses = PoseSource(track=None, static_pose=config.static_pose)
            else:
                poses = PoseSource(track=track, body_from_sensor=log.tf_tree().lookup(body_frame, batch[0].frame_id))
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
