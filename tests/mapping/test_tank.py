"""The simulated test tank (issue 21's acceptance): a mechanical scanning sonar on a fixed mount, its scan lines
logged as PointCloud2 profiles, PointCloud profiles and the driver's own message, each mapped with no option but
the resolution; scored against the tank's true mesh."""

from __future__ import annotations

import json

import numpy as np
import open3d as o3d
import pytest
import yaml

from auvpost.sim.scene import TANK_HALF
from tests.helpers import run_cli

RES = 0.05
ENCODINGS = ("pointcloud2", "pointcloud", "custom")


@pytest.fixture(scope="module")
def tank(tmp_path_factory):
    root = tmp_path_factory.mktemp("tank")
    out = {}
    for enc in ENCODINGS:
        dive = root / enc
        result = run_cli("simulate", "--scene", "tank", "--out", dive, "--scan-message", enc)
        assert result.exit_code == 0, result.stderr
        if enc == "custom":  # undeclared, the driver's type is no sonar; auvpost info says how to declare it
            undeclared = run_cli("map", dive, "--out", root / "undeclared", "--resolution", RES)
            assert undeclared.exit_code == 2 and "ingest.custom" in undeclared.stderr
            info = run_cli("info", dive, "--json")
            assert info.exit_code == 0, info.stderr
            (entry,) = [t for t in json.loads(info.stdout)["topics"] if t["topic"] == "/sonar/scan_line"]
            out["info"] = entry
            (dive / "auvpost.yaml").write_text(yaml.safe_dump({"ingest": {"custom": [entry["suggested"]]}}))
        result = run_cli("map", dive, "--out", root / f"ws_{enc}", "--resolution", RES)
        assert result.exit_code == 0, result.stderr
        out[enc] = (dive, root / f"ws_{enc}" / "map")
    return out


def _occupied(m) -> np.ndarray:
    return np.asarray(o3d.io.read_point_cloud(str(m / "occupied.ply")).points)


def _truth(dive) -> o3d.t.geometry.RaycastingScene:
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(o3d.io.read_triangle_mesh(str(dive / "truth" / "scene.ply"))))
    return scene


@pytest.mark.parametrize("enc", ENCODINGS)
def test_the_tank_maps_onto_its_walls_and_objects(tank, enc):
    dive, m = tank[enc]
    summary = json.loads((m / "summary.json").read_text())
    assert summary["frame"] == "map" and summary["resolution"] == RES  # placed by the head's mount on /tf_static
    pts = _occupied(m)
    truth = _truth(dive)
    nearest = truth.compute_closest_points(o3d.core.Tensor(pts.astype(np.float32)))["points"].numpy()
    within = np.abs(nearest - pts).max(axis=1) <= 1.5 * RES  # the surface passes through this voxel or a neighbour
    assert len(pts) > 300 and np.mean(within) >= 0.95
    water = np.all(np.abs(pts[:, :2]) < np.array(TANK_HALF) - 2 * RES, axis=1) & ~within
    assert np.mean(water) < 0.02
    # the scanned band: the walls at the head's depth, every sample the head can see (not behind an object)
    head = np.loadtxt(dive / "truth" / "trajectory.csv", delimiter=",", skiprows=1, max_rows=1)[1:4]
    s = np.arange(-1.0, 1.0, RES / 4)
    hx, hy = TANK_HALF
    ring = np.concatenate([np.column_stack([s * hx, np.full_like(s, sy * hy)]) for sy in (-1, 1)]
                          + [np.column_stack([np.full_like(s, sx * hx), s * hy]) for sx in (-1, 1)])
    wall = np.column_stack([ring, np.full(len(ring), head[2])])
    d = wall - head
    dist = np.linalg.norm(d, axis=1)
    rays = np.column_stack([np.broadcast_to(head, d.shape), d / dist[:, None]]).astype(np.float32)
    visible = truth.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy() > dist - 0.02
    occupied = {tuple(c) for c in np.floor(pts / RES).astype(int)}
    near = [(a, b, c) for a in (-1, 0, 1) for b in (-1, 0, 1) for c in (-1, 0, 1)]
    seen = [any(tuple(np.floor(p / RES).astype(int) + o) in occupied for o in near) for p in wall[visible]]
    assert visible.mean() > 0.8 and np.mean(seen) >= 0.9


def test_the_three_encodings_give_the_same_map(tank):
    maps = [np.sort(_occupied(tank[enc][1]), axis=0) for enc in ENCODINGS]
    for other in maps[1:]:
        assert other.shape == maps[0].shape and np.allclose(other, maps[0], atol=1e-6)


def test_info_shows_the_drivers_fields_and_the_mapping_it_suggests(tank):
    entry = tank["info"]
    assert entry["type"] == "scanning_sonar_msgs/msg/ScanLine" and entry["role"] == "other"
    assert {"path": "head_angle", "type": "float32"} in entry["fields"] and {"path": "data", "type": "uint8[]"} in entry["fields"]
    # its head angle spans 0–399: gradians, the only unit that reaches past 360
    assert entry["suggested"] == {"topic": "/sonar/scan_line", "kind": "profile", "angle": "head_angle",
                                  "angle_unit": "grad", "intensities": "data", "range": "range"}


def test_a_fan_across_the_aperture_spreads_the_returns_over_it(tank, tmp_path):
    dive, centre = tank["pointcloud2"]
    config = tmp_path / "fan.yaml"
    config.write_text("map:\n  aperture: fan\n  aperture_rays: 5\n  vertical_aperture_deg: 20.0\n")
    result = run_cli("map", dive, "--out", tmp_path / "ws", "--resolution", RES, "--config", config)
    assert result.exit_code == 0, result.stderr
    z_centre, z_fan = _occupied(centre)[:, 2], _occupied(tmp_path / "ws" / "map")[:, 2]
    head_z = np.loadtxt(dive / "truth" / "trajectory.csv", delimiter=",", skiprows=1, max_rows=1)[3]
    assert np.ptp(z_centre) <= 4 * RES  # the centre ray: one ring at the head's depth
    # the fan's rays end ±10° off the plane: at the farthest wall (≈ 6.9 m) ±1.2 m; nearer walls less
    reach = np.abs(z_fan - head_z).max()
    assert 6.9 * np.sin(np.deg2rad(10)) - 3 * RES <= reach <= 6.9 * np.sin(np.deg2rad(10)) + 2 * RES
