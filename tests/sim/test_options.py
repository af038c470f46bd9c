"""Simulator options: the other sonar message types, raw images, log formats, an external mesh."""

from __future__ import annotations

import numpy as np
import open3d as o3d
import pytest

from auvpost.io.bag import DiveLog
from auvpost.io.records import Role
from auvpost.sim.config import SimConfig
from tests.helpers import assert_clean_error, mbes_world_points, run_cli, scene_distance


@pytest.mark.parametrize("message", ["laserscan", "pointcloud2"])
def test_other_sonar_messages_place_returns_on_the_scene(tmp_path, message):
    out = tmp_path / message
    result = run_cli("simulate", "--out", out, "--duration", "30", "--no-photo", "--sonar-message", message,
                     "--ping-rate", "4", "--seed", "2")
    assert result.exit_code == 0, result.stderr
    pts, ranges = mbes_world_points(out)
    cfg = SimConfig().mbes
    dist = scene_distance(out)(pts)
    assert len(pts) > 10_000
    assert np.mean(dist < 4 * (cfg.range_noise + cfg.range_noise_rel * ranges)) > 0.995


@pytest.mark.parametrize("fmt, name", [("db3", "dive"), ("bag", "dive.bag")])
def test_formats_and_raw_images(tmp_path, fmt, name):
    cfg = tmp_path / "sim.yaml"
    cfg.write_text("sim: {camera: {jpeg_quality: 0, width: 160, height: 120, rate: 0.5}, mbes: {rate: 1.0}}\n")
    out = tmp_path / "dive"
    result = run_cli("simulate", "--out", out, "--scene", "flat", "--format", fmt, "--config", cfg)
    assert result.exit_code == 0, result.stderr
    assert (out / name).exists()
    with DiveLog(out) as log:
        types = {t.name: t.msgtype for t in log.topics()}
        assert types[log.topic_for(Role.STEREO_LEFT)] == "sensor_msgs/msg/Image"
        frame = next(log.stereo())
        assert frame.left.shape == (120, 160, 3) and frame.left.std() > 3


def test_external_mesh_is_placed_as_an_extra_object(tmp_path):
    mesh = o3d.geometry.TriangleMesh.create_box(1.0, 1.0, 3.0)
    path = tmp_path / "pillar.ply"
    o3d.io.write_triangle_mesh(str(path), mesh)
    out = tmp_path / "dive"
    result = run_cli("simulate", "--out", out, "--duration", "5", "--no-photo", "--extra-mesh", path)
    assert result.exit_code == 0, result.stderr
    scene = o3d.io.read_triangle_mesh(str(out / "truth" / "scene.ply"))
    base = run_cli("simulate", "--out", tmp_path / "plain", "--duration", "5", "--no-photo")
    assert base.exit_code == 0
    plain = o3d.io.read_triangle_mesh(str(tmp_path / "plain" / "truth" / "scene.ply"))
    assert len(scene.triangles) == len(plain.triangles) + len(mesh.triangles)
    missing = run_cli("simulate", "--out", tmp_path / "x", "--extra-mesh", tmp_path / "nope.ply")
    assert missing.exit_code == 2 and "does not exist" in missing.stderr


def test_a_scan_mission_that_is_not_one_is_one_line(tmp_path):
    missing = run_cli("simulate", "--out", tmp_path / "a", "--mission", tmp_path / "none.yaml")
    assert_clean_error(missing, "cannot read the scan mission")
    survey = tmp_path / "survey.yaml"
    survey.write_text("format: auvpost-mission-1\nelements:\n- {motion: track, action: mbes_survey, path: [[0, 0, -5]]}\n")
    assert_clean_error(run_cli("simulate", "--out", tmp_path / "b", "--mission", survey), "has no scan views")
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


def test_the_tank_has_no_survey_legs_for_a_side_scan(tmp_path):
    """--sidescan flies on survey legs; the tank has none, so its dive has no side-scan and declares none."""
    dive = tmp_path / "tank"
    result = run_cli("simulate", "--scene", "tank", "--out", dive, "--sidescan")
    assert result.exit_code == 0, result.stderr
    assert not (dive / "sidescan.xtf").exists()
    assert "custom" not in (dive / "auvpost.yaml").read_text()
    with DiveLog(dive) as log:
        assert not log.topics_with(Role.SIDESCAN)
