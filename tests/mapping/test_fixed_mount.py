"""A sonar on a fixed mount (tank, tripod): no navigation, a static pose, sensor_msgs/PointCloud pings."""

from __future__ import annotations

import json

import numpy as np
import open3d as o3d

from auvpost.io import encode
from auvpost.io.records import SonarPing
from auvpost.io.writer import LogFormat, LogWriter
from tests.helpers import assert_clean_error, run_cli


def test_static_pose_maps_a_tank_floor(tmp_path):
    path = tmp_path / "tank.bag"
    beams = 64
    ang = np.linspace(-0.9, 0.9, beams)
    rng = np.random.default_rng(0)
    with LogWriter(path, LogFormat.BAG) as w:
        for i in range(40):
            yaw = np.deg2rad(i * 4.5)  # a rotating head: the fan sweeps the floor
            dirs = np.stack([np.sin(ang) * np.cos(yaw), np.sin(ang) * np.sin(yaw), -np.cos(ang)], axis=1)
            r = 3.0 / np.cos(ang) + rng.normal(0, 0.005, beams)  # floor 3 m below the head
            ping = SonarPing(float(i), "sonar", dirs, r, np.full(beams, 50.0), np.ones(beams, bool), ang,
                             np.zeros(beams), 20.0)
            w.write("/sonar/points", "sensor_msgs/msg/PointCloud", float(i), encode.point_cloud(w, ping))
    ws = tmp_path / "ws"
    no_pose = run_cli("map", path, "--out", ws)
    assert_clean_error(no_pose, "navigation")
    result = run_cli("map", path, "--out", ws, "--static-pose", "1 2 0 0 0 0 1", "--resolution", "0.05")
    assert result.exit_code == 0, result.stderr
    summary = json.loads((ws / "map" / "summary.json").read_text())
    assert summary["beams_hit"] == 40 * beams
    pts = np.asarray(o3d.io.read_point_cloud(str(ws / "map" / "occupied.ply")).points)
    assert np.all(np.abs(pts[:, 2] + 3.0) <= 0.05)  # on the floor, within one voxel
    assert np.hypot(pts[:, 0] - 1, pts[:, 1] - 2).max() < 3.0 * np.tan(0.9) + 0.1
