"""Decoders from deserialised ROS messages to auvpost records, one per supported message type."""

from __future__ import annotations

import functools
import operator
from dataclasses import dataclass
from enum import StrEnum

import cv2
import numpy as np
from rosbags.image import message_to_cvimage

from auvpost.errors import check_options
from auvpost.geometry import R_ENU_NED, R_FLU_FRD, matrix_to_quat, quat_to_matrix
from auvpost.io.records import CameraCalibration, NavSample, SonarPing, Transform

NAV_TYPES = (
    "nav_msgs/msg/Odometry",
    "geometry_msgs/msg/PoseWithCovarianceStamped",
    "geometry_msgs/msg/PoseStamped",
)
SONAR_TYPES = (
    "sensor_msgs/msg/LaserScan",
    "sensor_msgs/msg/PointCloud2",
    "sensor_msgs/msg/PointCloud",
    "marine_acoustic_msgs/msg/SonarDetections",
    "acoustic_msgs/msg/SonarDetections",
    "marine_acoustic_msgs/msg/ProjectedSonarImage",
    "acoustic_msgs/msg/ProjectedSonarImage",
    "marine_acoustic_msgs/msg/RawSonarImage",
    "acoustic_msgs/msg/RawSonarImage",
)
IMAGING_SONAR_TYPES = tuple(t for t in SONAR_TYPES if t.endswith("SonarImage"))  # intensities, not detections
IMAGE_TYPES = ("sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage")
CAMERA_INFO_TYPE = "sensor_msgs/msg/CameraInfo"
TF_TYPE = "tf2_msgs/msg/TFMessage"
IMU_TYPE = "sensor_msgs/msg/Imu"
DEPTH_TYPES = ("sensor_msgs/msg/FluidPressure",)
FIX_TYPES = ("sensor_msgs/msg/NavSatFix",)


_FLAG = operator.attrgetter("flag")


class SonarConvention(StrEnum):
    """How marine_acoustic_msgs beam angles map to the sensor frame (changed in marine_acoustic_msgs 1.1.0)."""

    Z_BORESIGHT = "z_boresight"  # ≥ 1.1: boresight +z, fan in the y–z plane, tx angle towards +x
    X_BORESIGHT = "x_boresight"  # acoustic_msgs / < 1.1: boresight +x, fan in the x–y plane (ALGORITHMS.md eq. 1)


class CloudReading(StrEnum):
    """How a point cloud with intensities is read (per topic: ingest.clouds)."""

    AUTO = "auto"  # profiles when its points run along a few rays (_profile_rays), else returns
    PROFILES = "profiles"  # intensity profiles: one beam per ray, its first return along the bins
    RETURNS = "returns"  # every point a return


@dataclass(frozen=True)
class ReturnDetector:
    """How a beam's return is found along its intensity profile (range bins of an imaging sonar's beam): the first
    bin past the blanking distance that starts a run of `min_run` bins above the threshold — the echo's leading
    edge. The brightest bin, which it replaces, picks the near field's ring-down and the multipath behind a wall."""

    blanking: float = 0.5  # m: the transducer's ring-down; nearer bins are not returns
    threshold: float | None = None  # intensity a return must exceed; None: the profile's own noise floor
    noise_k: float = 5.0  # the noise floor: median + k · 1.4826 · MAD of the bins ahead of the echo (first_returns)
    min_run: int = 2  # consecutive bins above the threshold (a speckle spike is one bin)

    def __post_init__(self) -> None:
        check_options(self, positive=("noise_k", "min_run"), non_negative=("blanking", "threshold"))


NOISE_MIN_BINS = 8  # bins a noise floor is measured over


def _noise_floor(p: np.ndarray, k: float) -> np.ndarray:
    """Per profile (rows of bins past the blanking): median + k · 1.4826 · MAD of the water ahead of its echo — the
    bins before the first that reaches half the profile's peak — or of all its bins where fewer than NOISE_MIN_BINS
    lie ahead (a profile of noise alone). An imaging sonar's seabed echo fills most of a beam's bins, so a floor over
    the whole profile would sit inside the echo."""
    ahead = np.argmax(p >= 0.5 * p.max(axis=1, keepdims=True), axis=1)
    window = np.where(ahead >= NOISE_MIN_BINS, ahead, p.shape[1])
    sample = np.where(np.arange(p.shape[1])[None, :] < window[:, None], p, np.nan)
    median = np.nanmedian(sample, axis=1)
    return median + k * 1.4826 * np.nanmedian(np.abs(sample - median[:, None]), axis=1)


def first_returns(profiles: np.ndarray, bin_ranges: np.ndarray, detector: ReturnDetector) -> tuple[np.ndarray, np.ndarray]:
    """(range, intensity) of each profile's return (rows of profiles, bins at bin_ranges, m); +inf and 0 where a
    profile has none: the beam saw nothing out to its last bin."""
    profiles = np.asarray(profiles, float)
    beams = profiles.shape[0]
    past = np.flatnonzero(bin_ranges >= detector.blanking)
    ranges, inten = np.full(beams, np.inf), np.zeros(beams)
    run = detector.min_run
    if len(past) < run:
        return ranges, inten
    p = profiles[:, past]
    if detector.threshold is not None:
        threshold = np.full(beams, detector.threshold)
    else:
        threshold = _noise_floor(p, detector.noise_k)
    above = (p > threshold[:, None]).astype(np.int32)
    counts = np.cumsum(np.pad(above, ((0, 0), (1, 0))), axis=1)
    starts = (counts[:, run:] - counts[:, :-run]) == run  # bins i..i+run-1 all above
    found = starts.any(axis=1)
    first = np.argmax(starts, axis=1)
    ranges[found] = bin_ranges[past[first[found]]]
    inten[found] = p[found, first[found]]
    return ranges, inten


def stamp(msg: object) -> float:
    """Header stamp of a stamped message, float seconds."""
    s = msg.header.stamp
    return s.sec + s.nanosec * 1e-9


def _is_ned(frame_id: str) -> bool:
    return frame_id.lower().rstrip("/").endswith("_ned")


def _pose_arrays(pose: object) -> tuple[np.ndarray, np.ndarray]:
    p, q = pose.position, pose.orientation
    return np.array([p.x, p.y, p.z], float), np.array([q.x, q.y, q.z, q.w], float)


def position_fix(msg: object) -> tuple[float, float, float] | None:
    """(t, lon, lat) of a NavSatFix with a fix (status ≥ 0 and finite), else None."""
    if msg.status.status < 0 or not (np.isfinite(msg.latitude) and np.isfinite(msg.longitude)):
        return None
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9, float(msg.longitude), float(msg.latitude)


def navigation(msg: object, msgtype: str) -> NavSample:
    """Odometry / PoseWithCovarianceStamped / PoseStamped → NavSample in ENU (from NED when the frame is *_ned).

    A NED world goes with an FRD body (REP-105's *_ned convention), so both are converted: the world by
    R_ENU_NED on the left, the body by R_FLU_FRD on the right. The covariance is rotated into ENU axes.
    """
    if msgtype == "geometry_msgs/msg/PoseStamped":
        pose, cov = msg.pose, None
    else:
        pose, cov = msg.pose.pose, np.asarray(msg.pose.covariance, float).reshape(6, 6)
    position, orientation = _pose_arrays(pose)
    frame = msg.header.frame_id
    if _is_ned(frame):
        position = R_ENU_NED @ position
        orientation = matrix_to_quat(R_ENU_NED @ quat_to_matrix(orientation) @ R_FLU_FRD)
        if cov is not None:
            big = np.zeros((6, 6))
            big[:3, :3] = big[3:, 3:] = R_ENU_NED
            cov = big @ cov @ big.T
    if cov is not None and not np.any(cov):
        cov = None
    return NavSample(t=stamp(msg), position=position, orientation=orientation, covariance=cov, frame_id=frame)


def _unit(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    r = np.linalg.norm(v, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return v / r[:, None], r


@functools.lru_cache(maxsize=16)
def _beam_directions_cached(tx: bytes, rx: bytes, convention: SonarConvention) -> np.ndarray:
    tx_a, rx_a = np.frombuffer(tx, np.float32).astype(float), np.frombuffer(rx, np.float32).astype(float)
    ct = np.cos(tx_a)
    d = np.stack([np.sin(tx_a), np.sin(rx_a) * ct, np.cos(rx_a) * ct], axis=1)
    d = d[:, ::-1].copy() if convention is SonarConvention.X_BORESIGHT else d
    d.flags.writeable = False  # shared by every ping with the same beam pattern
    return d


def _beam_directions(tx: np.ndarray, rx: np.ndarray, convention: SonarConvention) -> np.ndarray:
    """Unit beam vectors of (tx, rx) angles; an MBES repeats its beam pattern, so patterns are cached."""
    return _beam_directions_cached(np.asarray(tx, np.float32).tobytes(), np.asarray(rx, np.float32).tobytes(), convention)


def _limits(ranges: np.ndarray, max_range: float, min_range: float = 0.0) -> np.ndarray:
    """Finite and within the limits (NaN compares False, silently)."""
    return (ranges > min_range) & (ranges <= max_range)


def sonar(msg: object, msgtype: str, *, convention: SonarConvention, max_range: float,
          detector: ReturnDetector = ReturnDetector(), cloud: CloudReading = CloudReading.AUTO) -> SonarPing:
    """Any supported sonar message → SonarPing (beams with no usable return are kept, flagged invalid; a beam
    whose intensity profile has no return has range +inf: it saw nothing out to its range)."""
    kind = msgtype.rsplit("/", 1)[-1]
    frame = msg.header.frame_id
    along_profiles = kind in ("ProjectedSonarImage", "RawSonarImage")
    if kind == "LaserScan":
        n = len(msg.ranges)
        angles = msg.angle_min + msg.angle_increment * np.arange(n)
        ranges = np.asarray(msg.ranges, float)
        dirs = np.stack([np.cos(angles), np.sin(angles), np.zeros(n)], axis=1)
        limit = min(max_range, msg.range_max) if msg.range_max > 0 else max_range
        valid = _limits(ranges, limit, msg.range_min)
        inten = np.asarray(msg.intensities, float) if len(msg.intensities) == n else np.zeros(n)
        offsets = msg.time_increment * np.arange(n)
    elif kind in ("PointCloud2", "PointCloud"):
        points, inten, point_times = _cloud_points(msg, kind)
        dirs, ranges = _unit(points)
        limit = max_range
        groups = None
        if cloud is not CloudReading.RETURNS:
            groups = _profile_rays(dirs, ranges) if inten is not None else None
            if cloud is CloudReading.PROFILES and groups is None:
                raise ValueError("declared as intensity profiles (ingest.clouds), but its points have no intensity "
                                 f"or do not run along rays of at least {PROFILE_MIN_BINS} bins")
        if groups is not None:  # a scanning sonar's scan line: range bins along a few rays
            dirs, ranges, inten, last_bin = _profile_returns(dirs, ranges, inten, groups, detector)
            limit = min(max_range, last_bin)
            along_profiles = True
        elif inten is None:
            inten = np.zeros(len(ranges))
        n = len(ranges)
        angles = np.arctan2(dirs[:, 1], dirs[:, 0])
        valid = _limits(ranges, max_range)
        offsets = point_times if point_times is not None and groups is None else np.zeros(n)
    elif kind == "SonarDetections":  # the hot path of MBES logs: as few array passes as possible
        twtt = np.asarray(msg.two_way_travel_times, np.float64)
        n = twtt.size
        ranges = twtt * (msg.ping_info.sound_speed / 2.0)
        valid = _limits(ranges, max_range)
        if len(msg.flags) == n:  # rosbags gives DetectionFlag objects, auvpost's fast reader their uint8 values
            flags = msg.flags if isinstance(msg.flags, np.ndarray) else np.frombuffer(bytes(map(_FLAG, msg.flags)), np.uint8)
            valid &= flags == 0
        rx = msg.rx_angles
        tx = msg.tx_angles if len(msg.tx_angles) == n else np.zeros(n, np.float32)
        dirs = _beam_directions(tx, rx, convention)
        angles = np.asarray(rx, np.float64)
        inten = msg.intensities if len(msg.intensities) == n else np.zeros(n, np.float32)
        # a beam's return time: stamp + tx delay + two-way travel time (NaN where there is no return)
        offsets = twtt + msg.tx_delays if len(msg.tx_delays) == n else twtt
        limit = max_range
    elif kind == "ProjectedSonarImage":
        ranges, inten, dirs, last_bin = _image_returns(msg, detector)
        n = len(ranges)
        angles = np.arctan2(dirs[:, 1], dirs[:, 2] if convention is SonarConvention.Z_BORESIGHT else dirs[:, 0])
        valid = _limits(ranges, max_range)
        offsets = np.zeros(n)
        limit = min(max_range, last_bin)
    elif kind == "RawSonarImage":  # beams by their angles, bins by their sample times
        c, rate = float(msg.ping_info.sound_speed), float(msg.sample_rate)
        if not (c > 0 and rate > 0):
            raise ValueError(f"a raw sonar image with sound speed {c} m/s and sample rate {rate} Hz")
        samples = int(msg.samples_per_beam)
        bins = (int(msg.sample0) + np.arange(samples)) * (c / (2.0 * rate))
        profiles = _image_profiles(msg.image, samples)
        n = profiles.shape[0]
        if len(msg.rx_angles) != n:
            raise ValueError(f"a raw sonar image of {n} beams with {len(msg.rx_angles)} rx angles")
        ranges, inten = first_returns(profiles, bins, detector)
        tx = msg.tx_angles if len(msg.tx_angles) == n else np.zeros(n, np.float32)
        dirs = _beam_directions(tx, msg.rx_angles, convention)
        angles = np.asarray(msg.rx_angles, np.float64)
        valid = _limits(ranges, max_range)
        delays = np.asarray(msg.tx_delays, float) if len(msg.tx_delays) == n else np.zeros(n)
        offsets = np.where(np.isfinite(ranges), delays + 2.0 * ranges / c, np.nan)
        limit = min(max_range, float(bins.max()))
    else:  # pragma: no cover - guarded by the caller's type check
        raise ValueError(msgtype)
    if not np.isfinite(ranges).all():  # NaN for any other non-finite range; +inf stays: no return
        ranges = np.where(np.isfinite(ranges) | np.isposinf(ranges), ranges, np.nan)
    return SonarPing(
        t=stamp(msg), frame_id=frame, directions=dirs, ranges=ranges, intensities=inten, valid=valid,
        angles=angles, time_offsets=offsets, max_range=float(limit), profiles=along_profiles,
        aperture=_vertical_aperture(msg) if along_profiles and hasattr(msg, "ping_info") else float("nan"),
    )


def _vertical_aperture(msg: object) -> float:
    """rad: an imaging sonar's vertical aperture, its beams' median tx beamwidth (NaN where the message has none)."""
    widths = np.asarray(msg.ping_info.tx_beamwidths, float)
    widths = widths[np.isfinite(widths) & (widths > 0)]
    return float(np.median(widths)) if len(widths) else float("nan")


_PC2_DTYPES = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8"}


PROFILE_MIN_BINS = 8  # a ray with at least this many points of a cloud is a profile of range bins
PROFILE_RAY_TOLERANCE = 1e-3  # rad between consecutive points' directions along one ray


def _profile_rays(dirs: np.ndarray, ranges: np.ndarray) -> list[np.ndarray] | None:
    """The point indices of each ray when a cloud with intensities is a set of intensity profiles — its points,
    in order, run along a few rays from the sensor (at least PROFILE_MIN_BINS each) — else None (a cloud of returns)."""
    n = len(ranges)
    if n < PROFILE_MIN_BINS or not np.isfinite(ranges).all():
        return None
    turn = np.linalg.norm(np.diff(dirs, axis=0), axis=1) > PROFILE_RAY_TOLERANCE
    groups = np.split(np.arange(n), np.flatnonzero(turn) + 1)
    if min(len(g) for g in groups) < PROFILE_MIN_BINS:
        return None
    # one ray each, not a fine scan whose neighbours chain: every point within the tolerance of its ray's first
    if any(np.linalg.norm(dirs[g] - dirs[g[0]], axis=1).max() > PROFILE_RAY_TOLERANCE for g in groups):
        return None
    return groups


def _profile_returns(dirs: np.ndarray, ranges: np.ndarray, inten: np.ndarray, groups: list[np.ndarray],
                     detector: ReturnDetector) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """One beam per ray: its mean direction and its first return (first_returns) along its bins by range."""
    if not np.isfinite(inten).all():
        raise ValueError("an intensity profile with NaN or infinite intensities")
    beam_dirs, beam_ranges, beam_inten = [], [], []
    for g in groups:
        order = g[np.argsort(ranges[g], kind="stable")]
        r, i = first_returns(inten[order][None, :], ranges[order], detector)
        beam_dirs.append(dirs[g].mean(axis=0))
        beam_ranges.append(r[0])
        beam_inten.append(i[0])
    unit, _ = _unit(np.array(beam_dirs))
    return unit, np.array(beam_ranges), np.array(beam_inten), float(ranges.max())


# per-point time fields of clouds as drivers log them: name → (scale to s, relative to the header stamp or not)
_CLOUD_TIMES = {"time": (1.0, True), "t": (1e-9, True), "timestamp": (1.0, False)}


def _cloud_points(msg: object, kind: str) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    """(points, intensities or None, each point's time after the header stamp in s or None) of a PointCloud /
    PointCloud2; the time from a `time` (s, Velodyne-type), `t` (ns, Ouster-type) or `timestamp` (absolute s) field."""
    if kind == "PointCloud":
        pts = np.array([[p.x, p.y, p.z] for p in msg.points], float).reshape(-1, 3)
        inten = None
        for ch in msg.channels:
            if ch.name.lower() in ("intensity", "intensities") and len(ch.values) == len(pts):
                inten = np.asarray(ch.values, float)
        return pts, inten, None
    endian = ">" if msg.is_bigendian else "<"
    fields = {f.name: f for f in msg.fields}
    clock = next((n for n in _CLOUD_TIMES if n in fields), None)
    names = [n for n in ("x", "y", "z", "intensity") if n in fields] + ([clock] if clock else [])
    dtype = np.dtype({
        "names": names,
        "formats": [endian + _PC2_DTYPES[fields[n].datatype] for n in names],
        "offsets": [fields[n].offset for n in names],
        "itemsize": msg.point_step,
    })
    count = msg.width * msg.height
    arr = np.frombuffer(np.asarray(msg.data, np.uint8).tobytes(), dtype=dtype, count=count)
    pts = np.stack([arr["x"], arr["y"], arr["z"]], axis=1).astype(float)
    inten = arr["intensity"].astype(float) if "intensity" in names else None
    times = None
    if clock:
        scale, relative = _CLOUD_TIMES[clock]
        times = arr[clock].astype(float) * scale
        if not relative:
            times -= msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
    return pts, inten, times


_SONAR_DTYPES = {0: "u1", 1: "i1", 2: "u2", 3: "i2", 4: "u4", 5: "i4", 8: "f4"}


def _image_profiles(img: object, samples: int) -> np.ndarray:
    """The (beams, samples) intensities of a SonarImageData holding `samples` rows of `beam_count` values."""
    beams = int(img.beam_count)
    dt = np.dtype((">" if img.is_bigendian else "<") + _SONAR_DTYPES.get(int(img.dtype), "u1"))
    data = np.frombuffer(np.asarray(img.data, np.uint8).tobytes(), dtype=dt)
    if samples < 1 or beams < 1:
        raise ValueError(f"a sonar image with {samples} range bins and {beams} beams")
    if data.size < beams * samples:
        raise ValueError(f"a sonar image of {beams} beams × {samples} bins holds only {data.size} samples")
    profiles = data[: beams * samples].reshape(samples, beams).T
    if not np.isfinite(profiles).all():
        raise ValueError("a sonar image with NaN or infinite intensities")
    return profiles


def _image_returns(msg: object, detector: ReturnDetector) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Per beam of a projected sonar image, its return along the beam's range bins (first_returns); and the last
    bin's range."""
    bins = np.asarray(msg.ranges, float)
    profiles = _image_profiles(msg.image, len(bins))
    ranges, inten = first_returns(profiles, bins, detector)
    vecs = np.array([[v.x, v.y, v.z] for v in msg.beam_directions], float).reshape(-1, 3)
    dirs, _ = _unit(vecs)
    if len(dirs) != profiles.shape[0]:
        raise ValueError(f"a sonar image of {profiles.shape[0]} beams with {len(dirs)} beam directions")
    return ranges, inten, dirs, float(bins.max())


def camera_info(msg: object) -> CameraCalibration:
    """CameraInfo → calibration; accepts ROS 1 (D, K, R, P) and ROS 2 (d, k, r, p) spellings."""
    def field(lower: str) -> np.ndarray:
        return np.asarray(getattr(msg, lower, None) if hasattr(msg, lower) else getattr(msg, lower.upper()), float)

    return CameraCalibration(
        width=int(msg.width), height=int(msg.height), K=field("k").reshape(3, 3), D=field("d").ravel(),
        R=field("r").reshape(3, 3), P=field("p").reshape(3, 4), distortion_model=str(msg.distortion_model),
        frame_id=msg.header.frame_id,
    )


def image(msg: object) -> np.ndarray:
    """Image or CompressedImage → uint8 array: BGR for colour, 2-D for mono."""
    enc = getattr(msg, "encoding", "").lower()
    if enc.startswith("mono") or enc in ("8uc1", "16uc1"):
        out = message_to_cvimage(msg)
    else:
        out = message_to_cvimage(msg, "bgr8")
    if out.dtype != np.uint8:
        out = cv2.normalize(out, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)
    return out


def transforms(msg: object, *, static: bool) -> list[Transform]:
    """TFMessage → transforms (child → parent)."""
    out = []
    for ts in msg.transforms:
        tr, rot = ts.transform.translation, ts.transform.rotation
        out.append(Transform(
            parent=ts.header.frame_id, child=ts.child_frame_id,
            translation=np.array([tr.x, tr.y, tr.z], float), rotation=np.array([rot.x, rot.y, rot.z, rot.w], float),
            t=float("-inf") if static else stamp(ts), static=static,
        ))
    return out
