"""auvpost's own typed records, decoded from ROS messages. Times are float seconds of header stamps (sensor time).

Poses are body → world: ``position`` is the body origin in the world frame and ``orientation`` (x, y, z, w)
rotates body vectors into the world frame. Worlds are ENU (REP-103) after ingest; bodies are FLU (base_link).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

import numpy as np


class Role(StrEnum):
    """What a topic is used for."""

    NAVIGATION = "navigation"
    NAVIGATION_AUX = "navigation_aux"
    POSITION_FIX = "position_fix"
    SONAR = "sonar"
    STEREO_LEFT = "stereo_left"
    STEREO_RIGHT = "stereo_right"
    CAMERA_INFO = "camera_info"
    TF = "tf"
    IMU = "imu"
    DEPTH = "depth"
    SIDESCAN = "sidescan"
    OTHER = "other"


@dataclass(frozen=True, slots=True)
class NavSample:
    """One navigation estimate of the vehicle body in the world frame."""

    t: float
    position: np.ndarray  # (3,) m, world ENU
    orientation: np.ndarray  # (4,) quaternion x, y, z, w, body → world
    covariance: np.ndarray | None  # (6, 6) x, y, z, rot x, rot y, rot z in world axes, or None
    frame_id: str


@dataclass(frozen=True, slots=True)
class SonarPing:
    """One sonar ping: beams as unit directions in the sensor frame with their ranges.

    ``angles`` is the across-track beam angle ψ (rad) where the sensor defines one (NaN otherwise);
    ``time_offsets`` is each beam's return time after ``t`` (tx delay + two-way travel time for MBES; NaN for a
    beam with no return).
    """

    t: float
    frame_id: str
    directions: np.ndarray  # (N, 3) unit vectors, sensor frame
    ranges: np.ndarray  # (N,) m, NaN where none
    intensities: np.ndarray  # (N,)
    valid: np.ndarray  # (N,) bool: finite range, not flagged, within the sensor's limits
    angles: np.ndarray  # (N,) rad
    time_offsets: np.ndarray  # (N,) s
    max_range: float = float("inf")
    profiles: bool = False  # its beams' returns were found along intensity profiles (scanning or imaging sonar)
    aperture: float = float("nan")  # rad: the beams' vertical aperture (full width) where the message gives it

    @property
    def beam_count(self) -> int:
        return int(self.ranges.shape[0])


@dataclass(frozen=True, slots=True)
class CameraCalibration:
    """A camera's calibration from sensor_msgs/CameraInfo (pixel units, OpenCV conventions)."""

    width: int
    height: int
    K: np.ndarray  # (3, 3)
    D: np.ndarray  # (n,)
    R: np.ndarray  # (3, 3) rectification rotation
    P: np.ndarray  # (3, 4) projection of the rectified camera; P[0, 3] = -f·baseline on the right camera
    distortion_model: str
    frame_id: str


@dataclass(frozen=True, slots=True)
class StereoFrame:
    """A left/right image pair taken together, with the calibration of each side (right None: a single camera)."""

    t: float
    left: np.ndarray  # (H, W, 3) uint8 BGR or (H, W) mono
    right: np.ndarray | None
    left_calibration: CameraCalibration | None
    right_calibration: CameraCalibration | None
    dt: float  # right stamp − left stamp, s


@dataclass(frozen=True, slots=True)
class Transform:
    """A rigid transform child → parent: p_parent = R(rotation) · p_child + translation."""

    parent: str
    child: str
    translation: np.ndarray  # (3,)
    rotation: np.ndarray  # (4,) x, y, z, w
    t: float = float("-inf")  # stamp; −inf for /tf_static
    static: bool = True


@dataclass(slots=True)
class TopicInfo:
    """One topic of a log, as `auvpost info` reports it."""

    name: str
    msgtype: str
    count: int
    role: Role
    rate_hz: float = 0.0


@dataclass(frozen=True, slots=True)
class SidescanPing:
    """One side-scan ping: both sides' samples from nadir outwards (XTF stores the port side from its far end, a
    ROS driver's order is declared), each sample slant_range / len(samples) of slant range; the sensor's fix and
    attitude at the ping."""

    index: int  # in its file (its topic)
    t: float  # s, UTC (POSIX)
    x: float  # longitude (deg) when geographic, else easting (m); NaN with no fix
    y: float  # latitude (deg) or northing (m)
    heading: float  # deg clockwise from north
    altitude: float  # m above the seabed, as logged (NaN when not)
    depth: float  # m below the surface
    sound_speed: float  # m/s
    port: np.ndarray  # (samples,) float32
    starboard: np.ndarray
    port_range: float  # m: slant range of the last port sample
    starboard_range: float
