"""The simulator against its own ground truth: sonar on the scene, CPs on the rendered corners, nav errors."""

from __future__ import annotations

import json

import cv2
import numpy as np
import open3d as o3d
import pytest

from auvpost.geometry import quat_to_matrix
from auvpost.io.bag import DiveLog
from auvpost.io.decode import stamp
from auvpost.io.records import Role
from auvpost.sim.config import SimConfig
from auvpost.sim.navigation import ATMOSPHERE, GRAVITY, WATER_DENSITY
from tests.helpers import mbes_world_points, run_cli, scene_distance, truth_track


@pytest.mark.parametrize("scene", ["manifold", "flat", "breakwater"])
def test_mbes_returns_lie_on_the_scene_within_the_noise(survey_dives, scene):
    dive = survey_dives[scene]
    cfg = SimConfig().mbes
    pts, ranges = mbes_world_points(dive, every=5)
    dist = scene_distance(dive)(pts)
    sigma = cfg.range_noise + cfg.range_noise_rel * ranges
    assert len(pts) > 5000
    assert np.median(dist / sigma) < 1.0  # |N(0,1)| has median 0.67; the distance to a surface is at most that
    assert np.mean(dist < 4 * sigma) > 0.995


def test_true_cps_project_onto_rendered_corners(photo_dive):
    truth = truth_track(photo_dive)
    objects = json.loads((photo_dive / "truth" / "objects.json").read_text())["objects"]
    cps = np.array([p for s in objects[0]["cp_sets_world"].values() for p in s.values()])
    ray = o3d.t.geometry.RaycastingScene()
    ray.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(o3d.io.read_triangle_mesh(str(photo_dive / "truth" / "scene.ply"))))
    errors = []
    with DiveLog(photo_dive) as log:
        tf = log.tf_tree()
        for frame in log.stereo():
            cal = frame.left_calibration
            cam = tf.lookup("base_link", cal.frame_id)
            pos, quat, _ = truth.interpolate(np.array([frame.t]))
            r_wc = quat_to_matrix(quat[0]) @ cam[:3, :3]
            origin = pos[0] + quat_to_matrix(quat[0]) @ cam[:3, 3]
            local = (cps - origin) @ r_wc
            px, _ = cv2.projectPoints(local.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), cal.K, cal.D)
            px = px.reshape(-1, 2)
            grey = cv2.cvtColor(frame.left, cv2.COLOR_BGR2GRAY)
            for p, l, w in zip(px, local, cps):
                if l[2] < 0.5 or not (12 <= p[0] < cal.width - 12 and 12 <= p[1] < cal.height - 12):
                    continue
                dirn = (w - origin) / np.linalg.norm(w - origin)
                hit = ray.cast_rays(o3d.core.Tensor(np.concatenate([origin, dirn])[None].astype(np.float32)))["t_hit"].numpy()[0]
                if hit < np.linalg.norm(w - origin) - 0.05:  # occluded
                    continue
                x0, y0 = int(p[0]) - 8, int(p[1]) - 8
                win = grey[y0:y0 + 17, x0:x0 + 17]
                corners = cv2.goodFeaturesToTrack(win, 5, 0.05, 3)
                if corners is None:
                    errors.append(np.inf)
                    continue
                corners = corners.reshape(-1, 2) + [x0, y0]
                errors.append(np.min(np.linalg.norm(corners - p, axis=1)))
    errors = np.array(errors)
    assert len(errors) >= 20
    assert np.median(errors) <= 2.0
    assert np.mean(errors <= 4.0) >= 0.8


def test_navigation_errors_follow_the_configured_model(photo_dive):
    cfg = SimConfig().nav
    truth = truth_track(photo_dive)
    usbl, depth, nav = [], [], []
    with DiveLog(photo_dive) as log:
        for topic, msgtype, _, msg in log.messages(["/nav/usbl", "/nav/pressure", "/nav/odometry"]):
            t = stamp(msg)
            pos, _, ok = truth.interpolate(np.array([t]), policy="skip")
            if not ok[0]:
                continue
            if topic == "/nav/usbl":
                p = msg.pose.pose.position
                usbl.append([p.x - pos[0, 0], p.y - pos[0, 1]])
            elif topic == "/nav/pressure":
                depth.append((msg.fluid_pressure - ATMOSPHERE) / (WATER_DENSITY * GRAVITY) + pos[0, 2])
            else:
                p = msg.pose.pose.position
                cov = np.asarray(msg.pose.covariance).reshape(6, 6)
                nav.append([p.x - pos[0, 0], p.y - pos[0, 1], cov[0, 0], cov[1, 1]])
    usbl, depth, nav = np.array(usbl), np.array(depth), np.array(nav)
    assert np.std(usbl) == pytest.approx(cfg.usbl_noise, rel=0.3)
    assert np.std(depth) == pytest.approx(cfg.depth_noise, rel=0.1)
    assert abs(np.mean(depth)) < 3 * cfg.depth_noise / np.sqrt(len(depth))
    z2 = (nav[:, 0] ** 2 / nav[:, 2] + nav[:, 1] ** 2 / nav[:, 3]) / 2  # normalised squared error, ≈ 1 if consistent
    assert 0.2 < np.mean(z2) < 3.0
    assert np.sqrt(np.mean(nav[:, 0] ** 2 + nav[:, 1] ** 2)) < cfg.usbl_noise * 1.5  # the filter beats a single fix


@pytest.mark.parametrize("scene", ["manifold", "flat", "breakwater"])
def test_every_scene_reads_back_with_every_role(survey_dives, scene):
    result = run_cli("info", survey_dives[scene], "--json")
    assert result.exit_code == 0, result.stderr
    roles = {t["role"] for t in json.loads(result.stdout)["topics"]}
    expected = {Role.NAVIGATION, Role.NAVIGATION_AUX, Role.SONAR, Role.STEREO_LEFT, Role.STEREO_RIGHT,
                Role.CAMERA_INFO, Role.TF, Role.IMU, Role.DEPTH}
    assert {r.value for r in expected} <= roles
