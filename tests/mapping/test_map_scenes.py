"""`auvpost map` on every simulated scene, against the simulator's truth."""

from __future__ import annotations

import json

import numpy as np
import open3d as o3d
import pytest
import tifffile
from scipy import ndimage

from tests.helpers import run_cli



@pytest.mark.parametrize("scene", ["manifold", "flat", "breakwater"])
def test_every_object_detected_and_nothing_else(mapped, scene):
    dive, m = mapped[scene]
    truth = {o["id"]: o for o in json.loads((dive / "truth" / "objects.json").read_text())["objects"]}
    summary = json.loads((m / "summary.json").read_text())
    dets = summary["detections"]
    matched = {d["matched_object"]: d for d in dets}
    assert set(matched) == set(truth), dets  # every object, and no detection on bare seabed
    assert len(dets) == len(truth)
    for oid, d in matched.items():
        err = np.linalg.norm(np.array(d["centroid"]) - np.array(truth[oid]["centroid"]))
        assert err <= 0.5, (oid, d["centroid"], truth[oid]["centroid"])


@pytest.mark.parametrize("scene", ["manifold", "flat", "breakwater"])
def test_occupied_voxels_lie_on_the_scene(mapped, scene):
    dive, m = mapped[scene]
    summary = json.loads((m / "summary.json").read_text())
    pts = np.asarray(o3d.io.read_point_cloud(str(m / "occupied.ply")).points)
    assert len(pts) == summary["voxels_occupied"] > 1000
    ray = o3d.t.geometry.RaycastingScene()
    ray.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(o3d.io.read_triangle_mesh(str(dive / "truth" / "scene.ply"))))
    dist = ray.compute_distance(o3d.core.Tensor(pts.astype(np.float32))).numpy()
    assert np.mean(dist <= summary["resolution"]) >= 0.95


def test_outputs_are_complete_and_readable(mapped):
    _, m = mapped["manifold"]
    for name in ("voxels.npz", "occupied.ply", "map.bt", "elevation.tif", "information.tif", "elevation.png",
                 "information.png", "detections.json", "summary.json", "config.yaml", ".done.json"):
        assert (m / name).exists(), name
    summary = json.loads((m / "summary.json").read_text())
    for key in ("rays_integrated", "resolution", "voxels_occupied", "voxels_free", "seconds", "peak_memory_mb"):
        assert key in summary
    with tifffile.TiffFile(m / "elevation.tif") as tif:
        page = tif.pages[0]
        assert page.tags["ModelPixelScaleTag"].value[:2] == (0.1, 0.1)
        e = page.asarray()
    grid = summary["elevation_grid"]
    assert e.shape == tuple(grid["shape"])
    assert -45 < np.nanmedian(e) < -35  # the seabed sits near z = -40 m


def test_rerun_skips_and_force_redoes(survey_dives, tmp_path):
    dive = survey_dives["flat"]
    first = run_cli("map", dive, "--out", tmp_path, "--resolution", "0.25")
    assert first.exit_code == 0 and "skipped" not in first.stdout
    again = run_cli("map", dive, "--out", tmp_path, "--resolution", "0.25")
    assert again.exit_code == 0 and "skipped" in again.stdout
    marker = (tmp_path / "map" / ".done.json").read_text()
    forced = run_cli("map", dive, "--out", tmp_path, "--resolution", "0.25", "--force")
    assert forced.exit_code == 0, forced.stderr
    assert "skipped" not in forced.stdout
    assert (tmp_path / "map" / ".done.json").read_text() != marker  # rebuilt: a new finish time
    before = (tmp_path / "map" / "detections.json").read_text()
    assert json.loads(before)["detections"]  # still finds the object at 0.25 m


def _truth_top(dive, xs, ys):
    """The truth scene's highest surface above each (x, y), by casting rays straight down."""
    mesh = o3d.t.geometry.TriangleMesh.from_legacy(o3d.io.read_triangle_mesh(str(dive / "truth" / "scene.ply")))
    ray = o3d.t.geometry.RaycastingScene()
    ray.add_triangles(mesh)
    rays = np.stack([xs, ys, np.full_like(xs, 100.0), np.zeros_like(xs), np.zeros_like(xs), -np.ones_like(xs)], 1)
    hit = ray.cast_rays(o3d.core.Tensor(rays.astype(np.float32)))["t_hit"].numpy()
    return 100.0 - hit


@pytest.mark.parametrize("scene", ["manifold", "flat", "breakwater"])
def test_gridded_elevation_fills_the_footprint_and_follows_the_seabed(mapped, scene):
    dive, m = mapped[scene]
    g = json.loads((m / "summary.json").read_text())["elevation_grid"]
    res, radius = g["resolution"], g["fill_radius_m"]
    assert res * np.sqrt(2) <= radius <= 1.0  # the spacing of the beams and pings at this survey's altitude and speed
    elevation = tifffile.imread(m / "elevation.tif")[::-1]
    coverage = tifffile.imread(m / "coverage.tif")[::-1]
    assert elevation.shape == coverage.shape == tuple(g["shape"])
    sounded, filled = coverage == 1, coverage == 2
    assert np.isfinite(elevation[sounded | filled]).all() and np.isnan(elevation[coverage == 0]).all()
    footprint = ndimage.binary_fill_holes(sounded | filled)
    empty = footprint & ~(sounded | filled)
    # an empty cell inside the surveyed footprint is a hole wider than the radius: none within reach of a sounding
    reach = ndimage.distance_transform_edt(~sounded) * res
    assert (reach[empty] > radius - 1e-6).all()
    assert empty.sum() <= 0.01 * footprint.sum()
    assert filled.sum() >= 0.2 * sounded.sum()  # the stripes between beams and pings are filled
    rows, cols = np.nonzero(sounded | filled)
    xs, ys = g["x0"] + (cols + 0.5) * res, g["y0"] + (rows + 0.5) * res
    error = elevation[rows, cols] - _truth_top(dive, xs, ys)
    z = np.nan_to_num(elevation, nan=-1e3)
    flat = ((ndimage.maximum_filter(z, 5) - ndimage.minimum_filter(z, 5)) < 0.15)[rows, cols]
    for kind in (sounded, filled):  # on the seabed, away from the structures' edges, within a few range σ
        assert np.median(np.abs(error[kind[rows, cols] & flat])) < 0.03, scene
