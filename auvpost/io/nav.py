"""Navigation track: the vehicle's logged poses, interpolated at sensor times with an explicit gap policy."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from enum import StrEnum

import numba
import numpy as np

from auvpost.geometry import quat_to_matrix, transform_matrix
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
        return self.interpolate(t, policy=GapPolicy.SKIP)[2]

    def interpolate(self, t: np.ndarray, *, policy: GapPolicy = GapPolicy.ERROR) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Positions (N, 3), orientations (N, 4) and the covered mask (N,) at times t (linear + slerp).

        With ``GapPolicy.ERROR`` an uncovered time raises; with ``SKIP`` its row is NaN and its mask False.
        """
        t = np.ascontiguousarray(np.atleast_1d(np.asarray(t, float)))
        as_f8 = np.ascontiguousarray  # one compiled kernel for every caller's arrays
        pos, quat, ok = _interpolate(as_f8(self.times, float), as_f8(self.positions, float),
                                     as_f8(self.orientations, float), float(self.max_gap), t)
        if policy is GapPolicy.ERROR and not ok.all():
            bad = float(t[~ok][0])
            raise IngestError(
                f"no navigation at t={bad:.3f} s (coverage {self.start:.3f}–{self.end:.3f} s, max gap {self.max_gap} s)",
                hint="raise ingest.max_nav_gap or use gap policy 'skip' to drop such data",
            )
        return pos, quat, ok

    def position_sigma(self) -> float:
        """Median horizontal 1-σ position uncertainty (m) from the covariances; NaN if the log had none."""
        var = self.covariances[:, 0, 0] + self.covariances[:, 1, 1]
        var = var[np.isfinite(var)]
        return float(np.sqrt(np.median(var) / 2.0)) if var.size else float("nan")


@numba.njit(cache=True, nogil=True)
def _interpolate(times, positions, orientations, max_gap, t):
    """(positions, orientations, covered) at times t: linear and shortest-arc slerp between the bracketing samples,
    NaN where t is outside the track or inside a gap longer than max_gap (a time on a sample is always covered).
    One pass per time, without the (N, 4) temporaries of a vectorised form."""
    n = len(t)
    pos = np.full((n, 3), np.nan)
    quat = np.full((n, 4), np.nan)
    ok = np.zeros(n, np.bool_)
    last = len(times) - 1
    for k in range(n):
        i = min(max(np.searchsorted(times, t[k], side="right"), 1), last)
        t0, t1 = times[i - 1], times[i]
        inside = times[0] <= t[k] <= times[last]
        if not inside or (t1 - t0 > max_gap and t[k] != t0 and t[k] != t1):
            continue
        ok[k] = True
        u = min(max((t[k] - t0) / (t1 - t0 if t1 > t0 else 1.0), 0.0), 1.0)
        for j in range(3):
            pos[k, j] = positions[i - 1, j] + u * (positions[i, j] - positions[i - 1, j])
        dot = 0.0
        for j in range(4):
            dot += orientations[i - 1, j] * orientations[i, j]
        sign = -1.0 if dot < 0 else 1.0
        theta = np.arccos(min(abs(dot), 1.0))
        sin_theta = np.sin(theta)
        if sin_theta < 1e-9:
            w0, w1 = 1.0 - u, u
        else:
            w0, w1 = np.sin((1.0 - u) * theta) / sin_theta, np.sin(u * theta) / sin_theta
        norm = 0.0
        for j in range(4):
            quat[k, j] = w0 * orientations[i - 1, j] + w1 * sign * orientations[i, j]
            norm += quat[k, j] * quat[k, j]
        norm = np.sqrt(norm)
        for j in range(4):
            quat[k, j] /= norm
    return pos, quat, ok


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
