"""Navigation track: the vehicle's logged poses, interpolated at sensor times with an explicit gap policy."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from enum import StrEnum

import numpy as np

from auvpost.geometry import quat_to_matrix, slerp, transform_matrix
from auvpost.io.errors import IngestError
from auvpost.io.records import NavSample


class GapPolicy(StrEnum):
    """What to do with a sensor time outside the navigation coverage or inside a gap."""

    ERROR = "error"  # raise IngestError
    SKIP = "skip"  # report the time as not covered; the caller drops that datum


@dataclass(frozen=True)
class NavTrack:
    """Time-sorted navigation samples as arrays; never extrapolates."""

    times: np.ndarray  # (K,) s
    positions: np.ndarray  # (K, 3) m
    orientations: np.ndarray  # (K, 4) x, y, z, w
    covariances: np.ndarray  # (K, 6, 6), NaN where the log carried none
    max_gap: float  # s: two samples further apart than this do not bracket an interpolation
    frame: str = ""  # the world frame of the positions (the log's header frame_id)

    @classmethod
    def from_samples(cls, samples: Iterable[NavSample], *, max_gap: float) -> NavTrack:
        rows = list(samples)
        if len(rows) < 2:
            raise IngestError(
                f"navigation has {len(rows)} sample(s); at least 2 are needed to interpolate",
                hint="check the navigation topic (--nav-topic)",
            )
        times = np.array([s.t for s in rows])
        if np.any(np.diff(times) < 0):
            bad = int(np.argmax(np.diff(times) < 0))
            raise IngestError(
                f"navigation stamps go backwards at sample {bad + 1} (t={times[bad + 1]:.3f} s after {times[bad]:.3f} s)",
                hint="the log's header stamps are not monotonic; fix the clock or re-stamp the topic",
            )
        cov = np.stack([s.covariance if s.covariance is not None else np.full((6, 6), np.nan) for s in rows])
        return cls(
            times=times,
            positions=np.stack([s.position for s in rows]),
            orientations=np.stack([s.orientation for s in rows]),
            covariances=cov,
            max_gap=float(max_gap),
            frame=rows[0].frame_id,
        )

    @property
    def start(self) -> float:
        return float(self.times[0])

    @property
    def end(self) -> float:
        return float(self.times[-1])

    def covered(self, t: np.ndarray) -> np.ndarray:
        """True where t lies within the track and not across a gap longer than max_gap."""
        t = np.asarray(t, float)
        idx = np.clip(np.searchsorted(self.times, t, side="right"), 1, len(self.times) - 1)
        inside = (t >= self.times[0]) & (t <= self.times[-1])
        at_sample = (self.times[idx - 1] == t) | (self.times[idx] == t)
        return inside & (at_sample | ((self.times[idx] - self.times[idx - 1]) <= self.max_gap))

    def interpolate(self, t: np.ndarray, *, policy: GapPolicy = GapPolicy.ERROR) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Positions (N, 3), orientations (N, 4) and the covered mask (N,) at times t (linear + slerp).

        With ``GapPolicy.ERROR`` an uncovered time raises; with ``SKIP`` its row is NaN and its mask False.
        """
        t = np.atleast_1d(np.asarray(t, float))
        ok = self.covered(t)
        if policy is GapPolicy.ERROR and not ok.all():
            bad = float(t[~ok][0])
            raise IngestError(
                f"no navigation at t={bad:.3f} s (coverage {self.start:.3f}–{self.end:.3f} s, max gap {self.max_gap} s)",
                hint="raise ingest.max_nav_gap or use gap policy 'skip' to drop such data",
            )
        idx = np.clip(np.searchsorted(self.times, t, side="right"), 1, len(self.times) - 1)
        t0, t1 = self.times[idx - 1], self.times[idx]
        u = np.clip((t - t0) / np.where(t1 > t0, t1 - t0, 1.0), 0.0, 1.0)
        pos = self.positions[idx - 1] + u[:, None] * (self.positions[idx] - self.positions[idx - 1])
        quat = slerp(self.orientations[idx - 1], self.orientations[idx], u)
        pos[~ok] = np.nan
        quat[~ok] = np.nan
        return pos, quat, ok

    def position_sigma(self) -> float:
        """Median horizontal 1-σ position uncertainty (m) from the covariances; NaN if the log had none."""
        var = self.covariances[:, 0, 0] + self.covariances[:, 1, 1]
        var = var[np.isfinite(var)]
        return float(np.sqrt(np.median(var) / 2.0)) if var.size else float("nan")


@dataclass
class Cameras:
    """World poses of the camera at each image (R_world←camera (N, 3, 3), centre (N, 3)) and its intrinsics."""

    rotations: np.ndarray
    centres: np.ndarray
    K: np.ndarray
    width: int
    height: int

    def world_from_camera(self, i: int) -> np.ndarray:
        """4 × 4 pose of image i: world ← camera."""
        return transform_matrix(self.centres[i], self.rotations[i])


def camera_poses(track, body_from_camera: np.ndarray, times: np.ndarray, calibration) -> Cameras:
    """Camera poses from the logged navigation and the mounting transform, at the image times."""
    pos, quat, ok = track.interpolate(np.asarray(times, float), policy=GapPolicy.SKIP)
    r_wb = quat_to_matrix(quat[ok])
    rot = r_wb @ body_from_camera[:3, :3]
    centre = pos[ok] + r_wb @ body_from_camera[:3, 3]
    return Cameras(rot, centre, np.asarray(calibration.K, float), int(calibration.width), int(calibration.height))
