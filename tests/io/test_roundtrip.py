"""Round trips: records → every message type → a log in each format → the ingest layer → the same records."""

from __future__ import annotations

import numpy as np
import pytest

from auvpost.geometry import R_ENU_NED, R_FLU_FRD, matrix_to_quat, quat_to_matrix
from auvpost.io import encode
from auvpost.io.bag import DiveLog, ReadOptions, TopicSelection
from auvpost.io.records import CameraCalibration, NavSample, Role, SonarPing, Transform
from auvpost.io.writer import LogFormat, LogWriter

SONAR_TOPICS = {
    "/mbes/detections": "marine_acoustic_msgs/msg/SonarDetections",
    "/mbes/old": "acoustic_msgs/msg/SonarDetections",
    "/mbes/scan": "sensor_msgs/msg/LaserScan",
    "/mbes/pc2": "sensor_msgs/msg/PointCloud2",
    "/scanner/points": "sensor_msgs/msg/PointCloud2",  # with each point's time, as a laser scanner's sweep
    "/mbes/pc": "sensor_msgs/msg/PointCloud",
    "/mbes/image": "marine_acoustic_msgs/msg/ProjectedSonarImage",
    "/mbes/raw": "marine_acoustic_msgs/msg/RawSonarImage",
}
NAV_TYPES = ["nav_msgs/msg/Odometry", "geometry_msgs/msg/PoseWithCovarianceStamped", "geometry_msgs/msg/PoseStamped"]


def _ping(t: float, rng: np.random.Generator, n: int = 16) -> SonarPing:
    ang = np.linspace(-1.0, 1.0, n)
    ranges = rng.uniform(5, 20, n)
    valid = np.ones(n, bool)
    valid[3] = False
    ranges[3] = np.nan
    return SonarPing(t=t, frame_id="mbes", directions=np.stack([np.zeros(n), np.sin(ang), np.cos(ang)], 1),
                     ranges=ranges, intensities=rng.uniform(10, 200, n).round(), valid=valid, angles=ang,
                     time_offsets=2 * np.nan_to_num(ranges) / 1500.0, max_range=100.0)


def _calibration(frame: str, tx: float) -> CameraCalibration:
    K = np.array([[500.0, 0, 319.5], [0, 501.0, 239.5], [0, 0, 1]])
    P = np.hstack([K, [[tx], [0], [0]]])
    return CameraCalibration(64, 48, K, np.array([-0.1, 0.01, 0.001, -0.002, 0.0]), np.eye(3), P, "plumb_bob", frame)


def _write(path, fmt, rng):
    truth = {"nav": {t: [] for t in NAV_TYPES}, "pings": [], "images": []}
    with LogWriter(path, fmt) as w:
        w.write("/tf_static", "tf2_msgs/msg/TFMessage", 99.0, encode.tf_message(
            w, [Transform("base_link", "mbes", np.array([0.5, 0.0, -0.3]), np.array([1.0, 0, 0, 0]))], 99.0))
        for i in range(6):
            t = 100.0 + 0.5 * i
            for k, mt in enumerate(NAV_TYPES):
                q = matrix_to_quat(quat_to_matrix(np.array([0, 0, np.sin(0.1 * i), np.cos(0.1 * i)])))
                s = NavSample(t, rng.normal(0, 10, 3), q, None if mt.endswith("PoseStamped") else np.diag(rng.uniform(0.01, 1, 6)),
                              "map")
                truth["nav"][mt].append(s)
                w.write(f"/nav/{k}", mt, t + 0.01, encode.navigation(w, s, mt))
            ping = _ping(t, rng)
            truth["pings"].append(ping)
            for topic, mt in SONAR_TOPICS.items():
                pkg = mt.split("/")[0]
                if mt.endswith("SonarDetections"):
                    msg = encode.sonar_detections(w, ping, tx_angles=np.zeros(ping.beam_count), package=pkg)
                elif mt.endswith("LaserScan"):
                    flat = SonarPing(**{**{f: getattr(ping, f) for f in ping.__slots__},
                                        "directions": np.stack([np.cos(ping.angles), np.sin(ping.angles), 0 * ping.angles], 1)})
                    msg = encode.laser_scan(w, flat)
                elif mt.endswith("PointCloud2"):
                    msg = encode.point_cloud2(w, ping, timed=topic == "/scanner/points")
                elif mt.endswith("PointCloud"):
                    msg = encode.point_cloud(w, ping)
                elif mt.endswith("RawSonarImage"):
                    msg = encode.raw_sonar_image(w, ping, bin_size=0.01)
                else:
                    msg = encode.projected_sonar_image(w, ping, bin_size=0.01)
                w.write(topic, mt, t + 0.02, msg)
            left = rng.integers(0, 255, (48, 64, 3), dtype=np.uint8)
            right = rng.integers(0, 255, (48, 64), dtype=np.uint8)
            truth["images"].append((t, left, right))
            for side, pix, compression in (("left", left, None), ("right", right, "png")):
                mt, msg = encode.image(w, t + (0.001 if side == "right" else 0.0), f"cam_{side}", pix, compression=compression)
                w.write(f"/stereo/{side}/image_raw", mt, t + 0.03, msg)
                cal = _calibration(f"cam_{side}", 0.0 if side == "left" else -50.0)
                w.write(f"/stereo/{side}/camera_info", "sensor_msgs/msg/CameraInfo", t + 0.03, encode.camera_info(w, t, cal))
    return truth


@pytest.mark.parametrize("fmt", list(LogFormat))
def test_every_message_type_round_trips(tmp_path, fmt):
    rng = np.random.default_rng(1)
    path = tmp_path / fmt.log_name()
    truth = _write(path, fmt, rng)
    with DiveLog(path) as log:
        roles = {t.name: t.role for t in log.topics()}
        assert roles["/stereo/left/image_raw"] is Role.STEREO_LEFT
        assert roles["/stereo/right/image_raw"] is Role.STEREO_RIGHT
        assert roles["/tf_static"] is Role.TF
        assert all(roles[t] is Role.SONAR for t in SONAR_TOPICS)
    for k, mt in enumerate(NAV_TYPES):
        with DiveLog(path, options=ReadOptions(topics=TopicSelection(nav=f"/nav/{k}"))) as log:
            got = list(log.navigation())
        assert len(got) == 6
        for a, b in zip(got, truth["nav"][mt]):
            assert a.t == pytest.approx(b.t, abs=1e-9)
            np.testing.assert_allclose(a.position, b.position)
            np.testing.assert_allclose(a.orientation, b.orientation)
            if b.covariance is None:
                assert a.covariance is None
            else:
                np.testing.assert_allclose(a.covariance, b.covariance)
    for topic in SONAR_TOPICS:
        with DiveLog(path, options=ReadOptions(topics=TopicSelection(sonar=topic))) as log:
            pings = list(log.sonar())
        assert len(pings) == 6
        for got, want in zip(pings, truth["pings"]):
            assert got.t == pytest.approx(want.t, abs=1e-9)
            np.testing.assert_array_equal(got.valid, want.valid)
            tol = 0.006 if topic in ("/mbes/image", "/mbes/raw") else 1e-5  # the nearest 1 cm bin
            np.testing.assert_allclose(got.ranges[want.valid], want.ranges[want.valid], atol=tol, rtol=1e-6)
            if topic == "/mbes/scan":
                np.testing.assert_allclose(got.angles, want.angles, atol=1e-6)
            else:
                np.testing.assert_allclose(got.directions[want.valid], want.directions[want.valid], atol=1e-6)
            if topic in ("/mbes/detections", "/mbes/old", "/scanner/points"):
                np.testing.assert_allclose(got.time_offsets[want.valid], want.time_offsets[want.valid], atol=1e-6)
                np.testing.assert_allclose(got.intensities, want.intensities, atol=1e-4)
    with DiveLog(path) as log:
        frames = list(log.stereo())
        tf = log.tf_tree().lookup("base_link", "mbes")
    assert len(frames) == 6
    for f, (t, left, right) in zip(frames, truth["images"]):
        assert f.t == pytest.approx(t, abs=1e-9)
        assert f.dt == pytest.approx(0.001, abs=1e-6)
        np.testing.assert_array_equal(f.left, left)
        np.testing.assert_array_equal(f.right, right)
    want = _calibration("cam_right", -50.0)
    got = frames[0].right_calibration
    for field in ("K", "D", "R", "P"):
        np.testing.assert_allclose(getattr(got, field), getattr(want, field))
    assert (got.width, got.height, got.distortion_model) == (64, 48, "plumb_bob")
    np.testing.assert_allclose(tf[:3, 3], [0.5, 0.0, -0.3])
    np.testing.assert_allclose(tf[:3, :3], np.diag([1.0, -1.0, -1.0]), atol=1e-12)


def test_ned_navigation_becomes_enu(tmp_path):
    path = tmp_path / "ned.mcap"
    yaw_ned = np.deg2rad(30.0)  # heading 30° east of north, body FRD
    q_ned = np.array([0, 0, np.sin(yaw_ned / 2), np.cos(yaw_ned / 2)])
    cov = np.diag([1.0, 4.0, 9.0, 0.1, 0.2, 0.3])
    with LogWriter(path, LogFormat.MCAP) as w:
        for i in range(3):
            s = NavSample(10.0 + i, np.array([100.0, 20.0, 35.0]), q_ned, cov, "world_ned")
            w.write("/nav", "nav_msgs/msg/Odometry", 10.0 + i, encode.navigation(w, s, "nav_msgs/msg/Odometry"))
    with DiveLog(path) as log:
        s = next(log.navigation())
    np.testing.assert_allclose(s.position, [20.0, 100.0, -35.0])  # east, north, up
    r = quat_to_matrix(s.orientation)
    forward = r @ [1, 0, 0]
    np.testing.assert_allclose(forward, [np.sin(yaw_ned), np.cos(yaw_ned), 0.0], atol=1e-12)  # still 30° east of north
    np.testing.assert_allclose(r @ [0, 0, 1], [0, 0, 1], atol=1e-12)  # FLU up is ENU up
    np.testing.assert_allclose(np.diag(s.covariance), [4.0, 1.0, 9.0, 0.2, 0.1, 0.3])
    assert R_ENU_NED @ R_ENU_NED == pytest.approx(np.eye(3)) and R_FLU_FRD @ R_FLU_FRD == pytest.approx(np.eye(3))


def test_topic_override_and_unknown_override(tmp_path):
    rng = np.random.default_rng(3)
    path = tmp_path / "dive.mcap"
    _write(path, LogFormat.MCAP, rng)
    with DiveLog(path, options=ReadOptions(topics=TopicSelection(nav="/nav/2"))) as log:
        assert log.topic_for(Role.NAVIGATION) == "/nav/2"
        assert log.roles["/nav/0"] is Role.NAVIGATION_AUX
    from auvpost.io.errors import IngestError
    with pytest.raises(IngestError, match="not in the log"):
        with DiveLog(path, options=ReadOptions(topics=TopicSelection(sonar="/nope"))):
            pass


def test_the_fast_readers_give_what_rosbags_gives(tmp_path):
    from rosbags.typesys import get_types_from_msg

    from auvpost.io.msgs import build_typestore, fast_reader

    path = tmp_path / LogFormat.MCAP.log_name()
    truth = _write(path, LogFormat.MCAP, np.random.default_rng(2))
    fields = ("two_way_travel_times", "tx_delays", "intensities", "tx_angles", "rx_angles")
    with DiveLog(path) as log:
        store = log.reader.typestore
        for topic in ("/mbes/detections", "/mbes/old"):
            msgtype = log.msgtype(topic)
            fast = fast_reader(store, msgtype)
            assert fast is not None
            raws = [raw for _, _, raw in log.raw_messages([topic])]
            assert len(raws) == len(truth["pings"])
            for raw in raws:
                a, b = store.deserialize_cdr(raw, msgtype), fast(raw)
                assert (b.header.frame_id, b.header.stamp.sec, b.header.stamp.nanosec) == \
                    (a.header.frame_id, a.header.stamp.sec, a.header.stamp.nanosec)
                assert (b.ping_info.frequency, b.ping_info.sound_speed) == (a.ping_info.frequency, a.ping_info.sound_speed)
                np.testing.assert_array_equal(b.flags, [f.flag for f in a.flags])
                assert b.flags[3] != 0  # the invalid beam's flag came through
                for name in fields:
                    np.testing.assert_array_equal(getattr(b, name), getattr(a, name))
        raws = [raw for _, _, raw in log.raw_messages(["/nav/0"])]
        assert log.msgtype("/nav/0") == "nav_msgs/msg/Odometry" and raws
        fast = fast_reader(store, "nav_msgs/msg/Odometry")
        for raw in raws:
            a, b = store.deserialize_cdr(raw, "nav_msgs/msg/Odometry"), fast(raw)
            assert (b.header.frame_id, b.child_frame_id, b.header.stamp.nanosec) == \
                (a.header.frame_id, a.child_frame_id, a.header.stamp.nanosec)
            for part in ("position", "orientation"):
                pa, pb = getattr(a.pose.pose, part), getattr(b.pose.pose, part)
                assert [getattr(pb, c, 0.0) for c in "xyzw"] == [getattr(pa, c, 0.0) for c in "xyzw"]
            np.testing.assert_array_equal(b.pose.covariance, a.pose.covariance)
            np.testing.assert_array_equal(b.twist.covariance, a.twist.covariance)
            assert (b.twist.twist.linear.x, b.twist.twist.angular.z) == (a.twist.twist.linear.x, a.twist.twist.angular.z)
    # a log defining the type otherwise (here an extra field) keeps rosbags' reader
    other = build_typestore(ros1=False, extra=get_types_from_msg(
        "std_msgs/Header header\nmarine_acoustic_msgs/PingInfo ping_info\nmarine_acoustic_msgs/DetectionFlag[] flags\n"
        "float32[] two_way_travel_times\nfloat32[] quality", "marine_acoustic_msgs/msg/SonarDetections"))
    assert fast_reader(other, "marine_acoustic_msgs/msg/SonarDetections") is None
    assert fast_reader(other, "sensor_msgs/msg/LaserScan") is None
