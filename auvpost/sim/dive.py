"""`auvpost simulate`: build a scene, fly the mission, log every sensor into a dive log, write the truth."""

from __future__ import annotations

import csv
import heapq
import shutil
from contextlib import nullcontext
from pathlib import Path

import numpy as np
import open3d as o3d
import yaml

from auvpost.geometry import matrix_to_quat, quat_to_matrix
from auvpost.io import encode
from auvpost.io.records import NavSample, SidescanPing, SonarPing, Transform
from auvpost.io.workspace import dumps
from auvpost.io.geo import LocalGrid
from auvpost.io.hydro.gsf import HEADING_STEP_DEG, POSITION_STEP_DEG, GsfWriter
from auvpost.io.hydro.records import SwathPing
from auvpost.io.nav import GapPolicy, NavTrack
from auvpost.io.writer import LogWriter
from auvpost.io.xtf import XtfWriter
from auvpost.progress import progress
from auvpost.sim.config import CameraRig, SceneKind, ScanMessage, SimConfig, SonarMessage
from auvpost.sim.errors import SimulationError
from auvpost.sim.mission import Phase, build_trajectory, sidescan_range
from auvpost.sim.scanner import SCANNER_FRAME, LaserScanner
from auvpost.sim.navigation import depth_to_pressure, simulate_navigation, truth_track
from auvpost.sim.scene import Scene, build_scene
from auvpost.sim.sonar import (SCAN_LINE_TYPE, SIDESCAN_TOPIC, SIDESCAN_TYPE, ImagingSonar, ScanningSonar, SideScan,
                               bin_centres, scan_line_types, sidescan_declaration, sidescan_types)
from auvpost.sim.sensors import (MBES_MOUNT_QUAT, SOUND_SPEED, RayScene, StereoRenderer, mbes_angles, mbes_directions,
                                 simulate_ping)

WORLD = "map"
BODY = "base_link"
SIDESCAN_NAME = "sidescan.xtf"
GSF_NAME = "dive.gsf"
PAYLOAD_EPOCH = 1_767_225_600.0  # s: the payloads' own clock (UTC) at the dive's t = 0 (2026-01-01 00:00)
# record time − header stamp per stream: transport and processing latency, as real logs show
LATENCY = {"nav": 0.004, "dr": 0.004, "usbl": 0.8, "depth": 0.01, "imu": 0.002, "sonar": 0.06, "image": 0.03, "tf": 0.0,
           "fls": 0.05, "sss": 0.0, "scan": 0.05}

# The LaserScan variant keeps its beams in the x–y plane: its mount carries the extra x ↔ z turn.
_LASER_TO_SONAR = np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])


def _sonar_mount_quat(message: SonarMessage) -> np.ndarray:
    if message is SonarMessage.LASERSCAN:
        return matrix_to_quat(quat_to_matrix(MBES_MOUNT_QUAT) @ _LASER_TO_SONAR)
    return MBES_MOUNT_QUAT


def simulate(config: SimConfig, out: Path) -> Path:
    """Write a whole simulated dive into the folder `out` (which must not hold a dive yet); returns `out`."""
    out = Path(out)
    if out.exists() and any(out.iterdir()):
        raise SimulationError(f"output folder {out} is not empty", hint="give a new folder or remove it")
    stage = out.with_name(f".{out.name}.partial")
    if stage.exists():
        shutil.rmtree(stage)
    stage.mkdir(parents=True)
    try:
        scene = build_scene(config)
        sidescan = config.sidescan.enabled and config.scene is not SceneKind.TANK  # on survey legs: the tank has none
        if sidescan:  # seabed out to the side-scan's reach
            scene.margin = max(scene.margin, sidescan_range(config))
        if config.scene is SceneKind.TANK:
            times, world_from_head = _write_tank_log(stage / config.format.log_name(), scene, config)
            pos = np.broadcast_to(world_from_head[:3, 3], (len(times), 3))
            quat = np.broadcast_to(matrix_to_quat(world_from_head[:3, :3]), (len(times), 4))
        else:
            traj = build_trajectory(scene, config, config.mbes.swath_deg / 2)
            nav = simulate_navigation(traj, config.nav, config.seed)
            times = _write_log(stage / config.format.log_name(), scene, traj, nav, config)
            pos, quat, _ = truth_track(traj).interpolate(times)
        _write_truth(stage / "truth", scene, times, pos, quat, config)
        _write_objects(stage / "objects.yaml", scene, config)
        # the navigation's datum, as a vehicle's configuration declares it: places the log's frame on the Earth
        # and its side-scan driver's topic
        ingest = {"origin": [config.origin_lon, config.origin_lat]}
        if sidescan:
            ingest["custom"] = [sidescan_declaration()]
        (stage / "auvpost.yaml").write_text(yaml.safe_dump({"ingest": ingest}, sort_keys=False))
        if out.exists():
            out.rmdir()
        stage.rename(out)
    finally:
        if stage.exists():
            shutil.rmtree(stage)
    return out


def _events(traj, nav, config: SimConfig) -> list[tuple[float, int, str, int]]:
    """(record time, tie-break, stream, index) of every message, in the order a logger would write them."""
    t0, t1 = traj.times[0], traj.times[-1]
    rng = np.random.default_rng(config.seed + 4000)
    streams = {
        "nav": nav.t, "dr": nav.t, "usbl": nav.usbl_t, "depth": nav.depth_t, "imu": nav.imu_t,
        "sonar": np.arange(t0, t1 - 0.2, 1.0 / config.mbes.rate),
    }
    if config.imaging_sonar.enabled:
        streams["fls"] = np.arange(t0, t1 - 0.2, 1.0 / config.imaging_sonar.rate)
    if config.sidescan.enabled:  # on the survey legs
        sss_t = np.arange(t0, t1 - 0.2, 1.0 / config.sidescan.rate)
        streams["sss"] = sss_t[np.interp(sss_t, traj.times, traj.phase) < 0.01]
    if config.photo_passes:
        cam_t = np.arange(t0, t1, 1.0 / config.camera.rate)
        in_photo = np.abs(np.interp(cam_t, traj.times, traj.phase) - Phase.PHOTO) < 0.01
        streams["image"] = cam_t[in_photo]
    if len(traj.sweeps):
        streams["scan"] = traj.sweeps[:, 0]
    events = [(t0, 0, "tf", 0)]
    for order, (name, times) in enumerate(sorted(streams.items()), start=1):
        jitter = rng.uniform(0, 0.001, len(times))
        done = config.scanner.sweep_time if name == "scan" else 0.0  # a sweep is logged once it is complete
        events += [(float(t + done + LATENCY[name] + j), order, name, i) for i, (t, j) in enumerate(zip(times, jitter))]
    heapq.heapify(events)
    return [heapq.heappop(events) for _ in range(len(events))], streams


def _write_log(path: Path, scene: Scene, traj, nav, config: SimConfig) -> np.ndarray:
    events, streams = _events(traj, nav, config)
    truth = truth_track(traj)
    rays = RayScene(scene)
    renderer = StereoRenderer(rays, config.camera) if "image" in streams else None
    fls = ImagingSonar(rays, config.imaging_sonar) if "fls" in streams else None
    scanner = LaserScanner(rays, config.scanner) if "scan" in streams else None
    angles = mbes_angles(config.mbes)
    sonar_dirs = mbes_directions(angles)
    mount = _sonar_mount_quat(config.mbes.message)
    sss = SideScan(rays, config.sidescan, config.seed, sidescan_range(config)) if "sss" in streams else None
    grid = LocalGrid(config.origin_lon, config.origin_lat) if sss or config.gsf else None
    cov_dr = np.zeros((6, 6))
    xtf = XtfWriter(path.parent / SIDESCAN_NAME, frequency_khz=config.sidescan.frequency_khz) if sss else nullcontext()
    gsf = GsfWriter(path.parent / GSF_NAME) if config.gsf else nullcontext()
    logged = NavTrack(nav.t, nav.position, nav.orientation, nav.covariance, max_gap=2.0) if config.gsf else None
    with (LogWriter(path, config.format, types=sidescan_types() if sss else None) as w, xtf as xw, gsf as gw,
          progress("simulating dive", total=len(events)) as advance):
        for t_rec, _, stream, i in events:
            advance(1)
            if stream == "tf":
                tfs = [Transform(BODY, "mbes", np.asarray(config.mbes.mount_xyz, float), mount)]
                if renderer is not None:
                    rq = matrix_to_quat(renderer.r_bc)
                    tfs += [Transform(BODY, renderer.left_cal.frame_id, renderer.left_mount, rq)]
                    if config.camera.rig is CameraRig.STEREO:
                        tfs.append(Transform(BODY, renderer.right_cal.frame_id, renderer.right_mount, rq))
                if fls is not None:
                    tfs.append(Transform(BODY, "fls", fls.mount, matrix_to_quat(fls.r_bs)))
                if scanner is not None:
                    tfs.append(Transform(BODY, SCANNER_FRAME, scanner.mount, np.array([0, 0, 0, 1.0])))
                if sss is not None:
                    tfs.append(Transform(BODY, "sidescan", sss.mount, np.array([0, 0, 0, 1.0])))
                w.write("/tf_static", "tf2_msgs/msg/TFMessage", t_rec, encode.tf_message(w, tfs, traj.times[0]))
            elif stream in ("nav", "dr"):
                position = nav.position[i] if stream == "nav" else nav.dr_position[i]
                cov = nav.covariance[i] if stream == "nav" else cov_dr
                sample = NavSample(nav.t[i], position, nav.orientation[i], cov, WORLD)
                topic = "/nav/odometry" if stream == "nav" else "/nav/dead_reckoning"
                w.write(topic, "nav_msgs/msg/Odometry", t_rec, encode.navigation(w, sample, "nav_msgs/msg/Odometry"))
            elif stream == "usbl":
                z = -np.interp(nav.usbl_t[i], nav.depth_t, nav.depth)
                cov = np.diag([config.nav.usbl_noise ** 2] * 2 + [config.nav.depth_noise ** 2, 0, 0, 0])
                sample = NavSample(nav.usbl_t[i], np.array([*nav.usbl_xy[i], z]), np.array([0, 0, 0, 1.0]), cov, WORLD)
                msgtype = "geometry_msgs/msg/PoseWithCovarianceStamped"
                w.write("/nav/usbl", msgtype, t_rec, encode.navigation(w, sample, msgtype))
            elif stream == "depth":
                msg = encode.fluid_pressure(w, nav.depth_t[i], "pressure", depth_to_pressure(nav.depth[i]),
                                            (1025 * 9.81 * config.nav.depth_noise) ** 2)
                w.write("/nav/pressure", "sensor_msgs/msg/FluidPressure", t_rec, msg)
            elif stream == "imu":
                msg = encode.imu(w, nav.imu_t[i], BODY, nav.imu_orientation[i], nav.imu_rate[i], nav.imu_accel[i])
                w.write("/imu/data", "sensor_msgs/msg/Imu", t_rec, msg)
            elif stream == "sonar":
                t = float(streams["sonar"][i])
                ping = simulate_ping(rays, config.mbes, t, lambda ts: truth.interpolate(ts)[:2],
                                     np.random.default_rng([config.seed, 5, i]))
                _write_ping(w, config, ping, angles, sonar_dirs, t_rec)
                if gw is not None:
                    gw.write(_swath(ping, logged, grid, config, quat_to_matrix(mount) @ sonar_dirs.T))
            elif stream == "sss":  # the driver's message in the log; the payload's own XTF: its clock, the vehicle's
                t = float(streams["sss"][i])  # fix, true heading, altitude
                pos, quat, _ = truth.interpolate([t])
                r_wb = quat_to_matrix(quat[0])
                port, starboard = sss.ping(r_wb, pos[0], np.random.default_rng([config.seed, 9, i]))
                cs = config.sidescan
                w.write(SIDESCAN_TOPIC, SIDESCAN_TYPE, t_rec, w.msg(
                    SIDESCAN_TYPE, header=w.header(t, "sidescan"), frequency=np.float32(cs.frequency_khz),
                    sound_speed=np.float32(SOUND_SPEED), sample_interval=np.float32(2 * sss.range / (SOUND_SPEED * sss.samples)),
                    port=port[::-1].copy(), starboard=starboard))
                lon, lat = grid.to_geographic(grid.origin[0] + pos[0, 0], grid.origin[1] + pos[0, 1])
                heading = grid.true_heading(grid.origin[0] + pos[0, 0], grid.origin[1] + pos[0, 1],
                                            np.rad2deg(np.arctan2(r_wb[0, 0], r_wb[1, 0])))
                altitude = float(pos[0, 2] - scene.seabed.height(pos[0, 0], pos[0, 1]))
                xw.write(SidescanPing(i, PAYLOAD_EPOCH + t, float(lon), float(lat), float(heading), altitude,
                                      float(-pos[0, 2]), SOUND_SPEED, port.astype(np.float32),
                                      starboard.astype(np.float32), sss.range, sss.range))
            elif stream == "scan":
                t0, tilt = traj.sweeps[i]
                ping = scanner.sweep(float(t0), float(tilt), lambda ts: truth.interpolate(ts)[:2],
                                     np.random.default_rng([config.seed, 10, i]))
                w.write("/scanner/points", "sensor_msgs/msg/PointCloud2", t_rec, encode.point_cloud2(w, ping, timed=True))
            elif stream == "fls":
                t = float(streams["fls"][i])
                pos, quat, _ = truth.interpolate([t])
                data = fls.image(quat_to_matrix(quat[0]), pos[0], np.random.default_rng([config.seed, 8, i]))
                w.write("/fls/image", "marine_acoustic_msgs/msg/ProjectedSonarImage", t_rec,
                        encode.sonar_image(w, t, "fls", fls.beam_directions(), fls.bins, data,
                                           vertical_aperture=np.deg2rad(config.imaging_sonar.vertical_aperture_deg)))
            elif stream == "image":
                t = float(streams["image"][i])
                pos, quat, _ = truth.interpolate([t])
                cameras = [("left", renderer.left_cal, "/stereo/left"), ("right", renderer.right_cal, "/stereo/right")]
                if config.camera.rig is CameraRig.MONO:
                    cameras = [("left", renderer.left_cal, "/camera")]
                for side, cal, ns in cameras:
                    pix = renderer.render(pos[0], quat[0], side, np.random.default_rng([config.seed, 6, i, side == "right"]))
                    compression = "jpeg" if config.camera.jpeg_quality > 0 else None
                    mtype, msg = encode.image(w, t, cal.frame_id, pix, compression=compression, quality=config.camera.jpeg_quality)
                    suffix = "/image_raw/compressed" if compression else "/image_raw"
                    w.write(f"{ns}{suffix}", mtype, t_rec, msg)
                    w.write(f"{ns}/camera_info", "sensor_msgs/msg/CameraInfo", t_rec, encode.camera_info(w, t, cal))
    times = np.unique(np.concatenate([nav.t, streams["sonar"], streams.get("image", np.zeros(0)), streams.get("scan", np.zeros(0))]))
    return times


def _swath(ping, logged: NavTrack, grid: LocalGrid, config: SimConfig, body_dirs: np.ndarray) -> SwathPing:
    """A ping as the vehicle's sonar processor logs it: every beam's sounding placed with the logged navigation at
    its reception time, then stated relative to the transducer at the ping's time, on its true heading (GSF)."""
    mount = np.asarray(config.mbes.mount_xyz, float)
    valid = np.isfinite(ping.ranges) & ~ping.flagged
    pos, quat, ok = logged.interpolate(ping.t + np.nan_to_num(ping.twtt), policy=GapPolicy.SKIP)
    valid &= ok
    r_wb = quat_to_matrix(np.where(ok[:, None], quat, [0, 0, 0, 1.0]))
    ends = pos + r_wb @ mount + np.einsum("nij,jn->ni", r_wb, body_dirs) * np.nan_to_num(ping.ranges)[:, None]
    p0, q0, _ = logged.interpolate([ping.t], policy=GapPolicy.SKIP)
    r0 = quat_to_matrix(q0[0])
    ref = p0[0] + r0 @ mount
    # the ping's position and true heading as GSF stores them; the soundings relative to those
    lon, lat = (np.round(np.asarray(v, float) / POSITION_STEP_DEG) * POSITION_STEP_DEG
                for v in grid.to_geographic(grid.origin[0] + ref[0], grid.origin[1] + ref[1]))
    e, n = grid.to_map(lon, lat)
    true = np.round(grid.true_heading(e, n, np.rad2deg(np.arctan2(r0[0, 0], r0[1, 0]))) / HEADING_STEP_DEG) * HEADING_STEP_DEG
    heading = np.deg2rad(float(grid.grid_heading(lon, lat, true)[0]))
    forward, starboard = np.array([np.sin(heading), np.cos(heading)]), np.array([np.cos(heading), -np.sin(heading)])
    offset = ends[:, :2] - [float(e) - grid.origin[0], float(n) - grid.origin[1]]
    return SwathPing(t=PAYLOAD_EPOCH + ping.t, lon=float(lon), lat=float(lat), heading=float(true), ref_height=float(ref[2]),
                     along=offset @ forward, across=offset @ starboard, depth=np.where(valid, -ends[:, 2], np.nan),
                     valid=valid, intensity=ping.intensities, travel_time=ping.twtt, sonar="simulated MBES")


def _write_ping(w: LogWriter, config: SimConfig, ping, angles: np.ndarray, sonar_dirs: np.ndarray, t_rec: float) -> None:
    valid = np.isfinite(ping.ranges) & ~ping.flagged
    if config.mbes.message is SonarMessage.LASERSCAN:
        dirs = sonar_dirs @ _LASER_TO_SONAR  # the same beams expressed in the laser's x–y frame
    else:
        dirs = sonar_dirs
    record = SonarPing(t=ping.t, frame_id="mbes", directions=dirs, ranges=ping.ranges, intensities=ping.intensities,
                       valid=valid, angles=angles, time_offsets=np.nan_to_num(ping.twtt), max_range=config.mbes.max_range)
    if config.mbes.message is SonarMessage.DETECTIONS:
        msgtype, msg = "marine_acoustic_msgs/msg/SonarDetections", encode.sonar_detections(w, record, tx_angles=np.zeros(len(angles)))
    elif config.mbes.message is SonarMessage.LASERSCAN:
        msgtype, msg = "sensor_msgs/msg/LaserScan", encode.laser_scan(w, record)
    else:
        msgtype, msg = "sensor_msgs/msg/PointCloud2", encode.point_cloud2(w, record)
    w.write("/mbes/detections" if config.mbes.message is SonarMessage.DETECTIONS else "/mbes/points", msgtype, t_rec, msg)


def _write_tank_log(path: Path, scene: Scene, config: SimConfig) -> tuple[np.ndarray, np.ndarray]:
    """The tank dive: the head's fixed pose on /tf_static (map ← sonar), then its scan lines in the configured
    encoding; returns (scan-line times, world ← head)."""
    cfg = config.scanning_sonar
    yaw = np.deg2rad(cfg.mount_yaw_deg)
    world_from_head = np.eye(4)
    world_from_head[:3, :3] = [[np.cos(yaw), -np.sin(yaw), 0.0], [np.sin(yaw), np.cos(yaw), 0.0], [0.0, 0.0, 1.0]]
    world_from_head[:3, 3] = cfg.mount_xyz
    head = ScanningSonar(RayScene(scene), cfg, world_from_head)
    steps = int(round(cfg.turns * cfg.steps_per_turn))
    times = np.arange(steps) / cfg.rate
    bins = bin_centres(cfg.range, cfg.bins)
    custom = cfg.message is ScanMessage.CUSTOM
    with LogWriter(path, config.format, types=scan_line_types() if custom else None) as w, \
            progress("simulating scan lines", total=steps) as advance:
        mount = Transform(WORLD, "sonar", world_from_head[:3, 3].copy(), matrix_to_quat(world_from_head[:3, :3]))
        w.write("/tf_static", "tf2_msgs/msg/TFMessage", 0.0, encode.tf_message(w, [mount], 0.0))
        for i, t in enumerate(times):
            advance(1)
            inten = head.profile(i, np.random.default_rng([config.seed, 7, i]))
            t_rec = float(t + LATENCY["sonar"])
            if custom:
                msg = w.msg(SCAN_LINE_TYPE, header=w.header(float(t), "sonar"),
                            head_angle=np.float32(400.0 * (i % cfg.steps_per_turn) / cfg.steps_per_turn),
                            range=np.float32(cfg.range), sound_speed=np.float32(SOUND_SPEED), gain=np.float32(0.5),
                            data=inten)
                w.write("/sonar/scan_line", SCAN_LINE_TYPE, t_rec, msg)
                continue
            a = head.angle(i)
            n = len(bins)
            ping = SonarPing(float(t), "sonar", np.tile([np.cos(a), np.sin(a), 0.0], (n, 1)), bins,
                             inten.astype(float), np.ones(n, bool), np.full(n, a), np.zeros(n), cfg.range)
            if cfg.message is ScanMessage.POINTCLOUD:
                w.write("/sonar/scan_line", "sensor_msgs/msg/PointCloud", t_rec, encode.point_cloud(w, ping))
            else:
                w.write("/sonar/scan_line", "sensor_msgs/msg/PointCloud2", t_rec, encode.point_cloud2(w, ping))
    return times, world_from_head


def _write_truth(folder: Path, scene: Scene, times: np.ndarray, pos: np.ndarray, quat: np.ndarray,
                 config: SimConfig) -> None:
    """The true track (body poses at the sensor times), the scene and each object as meshes, objects.json, and
    where the scene's frame lies on the Earth (georef.json: its UTM zone and origin)."""
    folder.mkdir()
    (folder / "georef.json").write_text(dumps(LocalGrid(config.origin_lon, config.origin_lat).as_dict()))
    with (folder / "trajectory.csv").open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(["t", "x", "y", "z", "qx", "qy", "qz", "qw"])
        for row in np.column_stack([times, pos, quat]):
            writer.writerow([f"{v:.6f}" if k == 0 else f"{v:.9f}" for k, v in enumerate(row)])
    o3d.io.write_triangle_mesh(str(folder / "scene.ply"), scene.mesh(), write_ascii=False)
    objects = []
    for obj in scene.objects:
        mesh = obj.world_mesh()
        o3d.io.write_triangle_mesh(str(folder / f"object_{obj.id}.ply"), mesh, write_ascii=False)
        v = np.asarray(mesh.vertices)
        lo, hi = v.min(0), v.max(0)
        objects.append({
            "id": obj.id, "type": obj.kind, "position": obj.position, "orientation": obj.orientation(),
            "yaw_deg": float(np.rad2deg(obj.yaw)), "centroid": (lo + hi) / 2, "bbox_min": lo, "bbox_max": hi,
            "height": obj.height(),
            "cp_sets": {k: {str(n): p for n, p in pts.items()} for k, pts in obj.cp_sets.items()},
            "cp_sets_world": {k: {str(n): obj.to_world(np.array([p]))[0] for n, p in pts.items()} for k, pts in obj.cp_sets.items()},
        })
    (folder / "objects.json").write_text(dumps({"frame": WORLD, "objects": objects}))


def _write_objects(path: Path, scene: Scene, config: SimConfig) -> None:
    """The a-priori object database: true CP geometry, object poses perturbed as a real database's are."""
    rng = np.random.default_rng(config.seed + 6000)
    items = []
    for obj in scene.objects:
        err = np.array([*rng.normal(0, config.object_position_sigma, 2), rng.normal(0, config.object_depth_sigma)])
        yaw = obj.yaw + np.deg2rad(rng.normal(0, config.object_yaw_sigma_deg))
        q = matrix_to_quat(np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1.0]]))
        items.append({
            "id": obj.id, "type": obj.kind,
            "position": [round(float(v), 4) for v in obj.position + err],
            "orientation": [round(float(v), 6) for v in q],
            "position_sigma": config.object_position_sigma, "depth_sigma": config.object_depth_sigma,
            "yaw_sigma_deg": config.object_yaw_sigma_deg,
            "cp_sets": [{"id": k, "points": {int(n): [round(float(c), 4) for c in p] for n, p in pts.items()}}
                        for k, pts in obj.cp_sets.items()],
            "targets": obj.targets,
        })
    path.write_text(yaml.safe_dump({"frame": WORLD, "objects": items}, sort_keys=False))
