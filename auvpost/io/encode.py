"""Encoders from auvpost records to ROS messages (the inverse of decode), for the simulator and the tests."""

from __future__ import annotations

import cv2
import numpy as np

from auvpost.io.records import CameraCalibration, NavSample, SonarPing, Transform
from auvpost.io.writer import LogFormat, LogWriter


def _vec3(w: LogWriter, v: np.ndarray, typ: str = "geometry_msgs/msg/Vector3") -> object:
    return w.msg(typ, x=float(v[0]), y=float(v[1]), z=float(v[2]))


def _quat(w: LogWriter, q: np.ndarray) -> object:
    return w.msg("geometry_msgs/msg/Quaternion", x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3]))


def _pose(w: LogWriter, s: NavSample) -> object:
    return w.msg("geometry_msgs/msg/Pose", position=_vec3(w, s.position, "geometry_msgs/msg/Point"), orientation=_quat(w, s.orientation))


def navigation(w: LogWriter, s: NavSample, msgtype: str, *, child_frame: str = "base_link") -> object:
    """NavSample → Odometry / PoseWithCovarianceStamped / PoseStamped (values as given: no frame conversion)."""
    header = w.header(s.t, s.frame_id)
    cov = np.zeros(36) if s.covariance is None else np.asarray(s.covariance, float).ravel()
    if msgtype == "geometry_msgs/msg/PoseStamped":
        return w.msg(msgtype, header=header, pose=_pose(w, s))
    pwc = w.msg("geometry_msgs/msg/PoseWithCovariance", pose=_pose(w, s), covariance=cov)
    if msgtype == "geometry_msgs/msg/PoseWithCovarianceStamped":
        return w.msg(msgtype, header=header, pose=pwc)
    zero = np.zeros(3)
    twist = w.msg("geometry_msgs/msg/Twist", linear=_vec3(w, zero), angular=_vec3(w, zero))
    twc = w.msg("geometry_msgs/msg/TwistWithCovariance", twist=twist, covariance=np.zeros(36))
    return w.msg("nav_msgs/msg/Odometry", header=header, child_frame_id=child_frame, pose=pwc, twist=twc)


def sonar_detections(w: LogWriter, ping: SonarPing, *, tx_angles: np.ndarray, sound_speed: float = 1500.0,
                     package: str = "marine_acoustic_msgs", frequency: float = 400e3) -> object:
    """A ping → SonarDetections: ranges as two-way travel times, invalid beams flagged DETECT_BAD_SONAR."""
    n = ping.beam_count
    twtt = np.where(np.isfinite(ping.ranges), 2.0 * ping.ranges / sound_speed, np.nan).astype(np.float32)
    flags = [w.msg(f"{package}/msg/DetectionFlag", flag=0 if ok else 1) for ok in ping.valid]
    info = w.msg(f"{package}/msg/PingInfo", frequency=frequency, sound_speed=sound_speed,
                 tx_beamwidths=np.full(n, 0.01, np.float32), rx_beamwidths=np.full(n, 0.01, np.float32))
    delays = (ping.time_offsets - np.nan_to_num(twtt)).astype(np.float32)
    return w.msg(
        f"{package}/msg/SonarDetections", header=w.header(ping.t, ping.frame_id), ping_info=info, flags=flags,
        two_way_travel_times=twtt, tx_delays=delays, intensities=ping.intensities.astype(np.float32),
        tx_angles=np.asarray(tx_angles, np.float32), rx_angles=ping.angles.astype(np.float32),
    )


def laser_scan(w: LogWriter, ping: SonarPing, *, range_min: float = 0.1) -> object:
    """A ping with evenly spaced angles → LaserScan (invalid beams as NaN)."""
    n = ping.beam_count
    inc = float((ping.angles[-1] - ping.angles[0]) / max(n - 1, 1))
    ranges = np.where(ping.valid, ping.ranges, np.nan).astype(np.float32)
    return w.msg(
        "sensor_msgs/msg/LaserScan", header=w.header(ping.t, ping.frame_id), angle_min=float(ping.angles[0]),
        angle_max=float(ping.angles[-1]), angle_increment=inc, time_increment=0.0, scan_time=0.0,
        range_min=range_min, range_max=float(ping.max_range), ranges=ranges, intensities=ping.intensities.astype(np.float32),
    )


def _points(ping: SonarPing) -> np.ndarray:
    r = np.where(ping.valid, ping.ranges, np.nan)
    return ping.directions * r[:, None]


def point_cloud2(w: LogWriter, ping: SonarPing, *, timed: bool = False) -> object:
    """A ping → PointCloud2 with x, y, z, intensity float32 fields (invalid beams as NaN points); timed adds each
    point's time after the header stamp (s, float32 `time`, as Velodyne-type drivers log it)."""
    pts = _points(ping)
    n = len(pts)
    names = ("x", "y", "z", "intensity") + (("time",) if timed else ())
    columns = [pts, ping.intensities] + ([ping.time_offsets] if timed else [])
    data = np.column_stack(columns).astype("<f4")
    fields = [w.msg("sensor_msgs/msg/PointField", name=name, offset=4 * i, datatype=7, count=1)
              for i, name in enumerate(names)]
    step = 4 * len(names)
    return w.msg(
        "sensor_msgs/msg/PointCloud2", header=w.header(ping.t, ping.frame_id), height=1, width=n, fields=fields,
        is_bigendian=False, point_step=step, row_step=step * n, data=np.frombuffer(data.tobytes(), np.uint8), is_dense=False,
    )


def point_cloud(w: LogWriter, ping: SonarPing) -> object:
    """A ping → sensor_msgs/PointCloud with an intensity channel."""
    pts = _points(ping)
    points = [w.msg("geometry_msgs/msg/Point32", x=float(p[0]), y=float(p[1]), z=float(p[2])) for p in pts]
    channel = w.msg("sensor_msgs/msg/ChannelFloat32", name="intensity", values=ping.intensities.astype(np.float32))
    return w.msg("sensor_msgs/msg/PointCloud", header=w.header(ping.t, ping.frame_id), points=points, channels=[channel])


def projected_sonar_image(w: LogWriter, ping: SonarPing, *, bin_size: float = 0.05, package: str = "marine_acoustic_msgs") -> object:
    """A ping → ProjectedSonarImage: one echo per beam (_echo_image), bins from 0 m."""
    bins = np.arange(0.0, _echo_extent(ping, bin_size), bin_size, dtype=np.float32)
    return sonar_image(w, ping.t, ping.frame_id, ping.directions, bins, _echo_image(ping, bins), package=package)


def sonar_image(w: LogWriter, t: float, frame_id: str, directions: np.ndarray, bins: np.ndarray, data: np.ndarray, *,
                package: str = "marine_acoustic_msgs", vertical_aperture: float | None = None) -> object:
    """A ProjectedSonarImage of uint8 intensities data (bins, beams), beams along directions (beams, 3), bins at
    ranges bins (m); the beams' vertical aperture (rad) as their tx beamwidths when given."""
    info, img = _image_parts(w, package, 1500.0, data)
    if vertical_aperture is not None:
        info.tx_beamwidths = np.full(len(directions), vertical_aperture, np.float32)
    return w.msg(f"{package}/msg/ProjectedSonarImage", header=w.header(t, frame_id), ping_info=info,
                 beam_directions=[_vec3(w, d) for d in directions], ranges=np.asarray(bins, np.float32), image=img)


def _echo_extent(ping: SonarPing, bin_size: float) -> float:
    """m of range an image of the ping's echoes covers: past the farthest, with room for its decay."""
    return float(np.nanmax(np.where(ping.valid, ping.ranges, 0.0))) + 4 * bin_size


def _image_parts(w: LogWriter, package: str, sound_speed: float, data: np.ndarray) -> tuple[object, object]:
    """(PingInfo, SonarImageData) of a sonar image whose uint8 data is (bins, beams)."""
    info = w.msg(f"{package}/msg/PingInfo", frequency=400e3, sound_speed=sound_speed,
                 tx_beamwidths=np.zeros(0, np.float32), rx_beamwidths=np.zeros(0, np.float32))
    img = w.msg(f"{package}/msg/SonarImageData", is_bigendian=False, dtype=0, beam_count=data.shape[1], data=data.ravel())
    return info, img


def _echo_image(ping: SonarPing, bins: np.ndarray) -> np.ndarray:
    """(bins, beams) uint8: each valid beam's echo, its leading edge at the bin of its range and decaying over the
    next two bins (as a pulse's echo spans several); no echo on an invalid beam."""
    data = np.zeros((len(bins), ping.beam_count), np.uint8)
    for i in np.flatnonzero(ping.valid):
        peak = max(4, min(255, int(ping.intensities[i]) or 200))
        k = int(np.argmin(np.abs(bins - ping.ranges[i])))
        data[k:k + 3, i] = [peak, peak // 2, peak // 4][: len(bins) - k]
    return data


def raw_sonar_image(w: LogWriter, ping: SonarPing, *, bin_size: float = 0.05, sound_speed: float = 1500.0,
                    package: str = "marine_acoustic_msgs") -> object:
    """A ping → RawSonarImage: beams by their rx angles (tx 0), samples every bin_size of range from sample 0."""
    n = ping.beam_count
    rate = sound_speed / (2.0 * bin_size)
    samples = int(np.ceil(_echo_extent(ping, bin_size) / bin_size))
    info, img = _image_parts(w, package, sound_speed, _echo_image(ping, np.arange(samples) * bin_size))
    return w.msg(f"{package}/msg/RawSonarImage", header=w.header(ping.t, ping.frame_id), ping_info=info,
                 sample_rate=float(rate), samples_per_beam=samples, sample0=0, tx_delays=np.zeros(n, np.float32),
                 tx_angles=np.zeros(n, np.float32), rx_angles=ping.angles.astype(np.float32), image=img)


def camera_info(w: LogWriter, t: float, cal: CameraCalibration) -> object:
    """Calibration → CameraInfo, spelled D/K/R/P for ROS 1 and d/k/r/p for ROS 2."""
    ros1 = w.fmt is LogFormat.BAG
    names = ("D", "K", "R", "P") if ros1 else ("d", "k", "r", "p")
    mats = dict(zip(names, (cal.D.astype(float), cal.K.ravel().astype(float), cal.R.ravel().astype(float), cal.P.ravel().astype(float))))
    roi = w.msg("sensor_msgs/msg/RegionOfInterest", x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
    return w.msg("sensor_msgs/msg/CameraInfo", header=w.header(t, cal.frame_id), height=cal.height, width=cal.width,
                 distortion_model=cal.distortion_model, binning_x=0, binning_y=0, roi=roi, **mats)


def image(w: LogWriter, t: float, frame_id: str, pixels: np.ndarray, *, compression: str | None = None,
          quality: int = 92) -> tuple[str, object]:
    """(msgtype, message) for a BGR or mono uint8 image: raw, or compressed as "png" or "jpeg"."""
    header = w.header(t, frame_id)
    if compression:
        params = [cv2.IMWRITE_JPEG_QUALITY, quality] if compression == "jpeg" else []
        ok, buf = cv2.imencode(".jpg" if compression == "jpeg" else ".png", pixels, params)
        return "sensor_msgs/msg/CompressedImage", w.msg("sensor_msgs/msg/CompressedImage", header=header,
                                                        format=compression, data=buf.ravel())
    mono = pixels.ndim == 2
    h, wd = pixels.shape[:2]
    return "sensor_msgs/msg/Image", w.msg(
        "sensor_msgs/msg/Image", header=header, height=h, width=wd, encoding="mono8" if mono else "bgr8",
        is_bigendian=0, step=wd * (1 if mono else 3), data=np.ascontiguousarray(pixels).ravel(),
    )


def tf_message(w: LogWriter, transforms: list[Transform], t: float) -> object:
    """Transforms → TFMessage (each stamped t)."""
    items = [
        w.msg("geometry_msgs/msg/TransformStamped", header=w.header(t, tf.parent), child_frame_id=tf.child,
              transform=w.msg("geometry_msgs/msg/Transform", translation=_vec3(w, tf.translation), rotation=_quat(w, tf.rotation)))
        for tf in transforms
    ]
    return w.msg("tf2_msgs/msg/TFMessage", transforms=items)


def imu(w: LogWriter, t: float, frame_id: str, orientation: np.ndarray, angular_velocity: np.ndarray,
        linear_acceleration: np.ndarray) -> object:
    cov = np.zeros(9)
    return w.msg("sensor_msgs/msg/Imu", header=w.header(t, frame_id), orientation=_quat(w, orientation),
                 orientation_covariance=cov, angular_velocity=_vec3(w, angular_velocity), angular_velocity_covariance=cov,
                 linear_acceleration=_vec3(w, linear_acceleration), linear_acceleration_covariance=cov)


def fluid_pressure(w: LogWriter, t: float, frame_id: str, pascal: float, variance: float) -> object:
    return w.msg("sensor_msgs/msg/FluidPressure", header=w.header(t, frame_id), fluid_pressure=float(pascal), variance=float(variance))


def nav_sat_fix(w: LogWriter, t: float, frame_id: str, lon: float, lat: float, altitude: float, *, fix: bool = True) -> object:
    """A GNSS fix (sensor_msgs/NavSatFix): status 0 (a fix) or −1 (none), GPS service."""
    status = w.msg("sensor_msgs/msg/NavSatStatus", status=0 if fix else -1, service=1)
    return w.msg("sensor_msgs/msg/NavSatFix", header=w.header(t, frame_id), status=status, latitude=float(lat),
                 longitude=float(lon), altitude=float(altitude), position_covariance=np.zeros(9),
                 position_covariance_type=0)
