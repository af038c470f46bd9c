"""A forward-looking imaging sonar on the manifold survey (issue 21's acceptance): its ProjectedSonarImage beams'
first returns, placed on the lower edge of their vertical aperture, map the seabed and find the manifold alone."""

from __future__ import annotations

import json

import numpy as np
import open3d as o3d
import pytest

from auvpost.io.bag import DiveLog
from auvpost.io.records import Role
from tests.helpers import run_cli


@pytest.fixture(scope="module")
def fls_dive(tmp_path_factory):
    root = tmp_path_factory.mktemp("fls")
    dive = root / "dive"
    result = run_cli("simulate", "--out", dive, "--no-photo", "--imaging-sonar", "--seed", "3")
    assert result.exit_code == 0, result.stderr
    maps = {}
    for aperture in ("centre", "lower_edge"):
        config = root / f"{aperture}.yaml"
        config.write_text(f"map:\n  aperture: {aperture}\n")
        result = run_cli("map", dive, "--out", root / aperture, "--sonar-topic", "/fls/image", "--config", config)
        assert result.exit_code == 0, result.stderr
        maps[aperture] = root / aperture / "map"
    return dive, maps


def _on_truth(dive, m) -> float:
    """Share of the occupied voxels within 0.2 m of the true scene."""
    pts = np.asarray(o3d.io.read_point_cloud(str(m / "occupied.ply")).points).astype(np.float32)
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(o3d.io.read_triangle_mesh(str(dive / "truth" / "scene.ply"))))
    return float(np.mean(np.abs(scene.compute_distance(o3d.core.Tensor(pts)).numpy()) < 0.2))


def test_the_imaging_sonar_alone_finds_the_manifold(fls_dive):
    dive, maps = fls_dive
    truth = json.loads((dive / "truth" / "objects.json").read_text())["objects"][0]
    detections = json.loads((maps["lower_edge"] / "detections.json").read_text())["detections"]
    (found,) = [d for d in detections if d["matched_object"] == truth["id"]]
    assert np.linalg.norm(np.array(found["centroid"][:2]) - truth["centroid"][:2]) <= 0.5


def test_the_first_return_lies_on_the_apertures_lower_edge_not_its_axis(fls_dive):
    dive, maps = fls_dive
    # tilted 25° down with a 20° aperture, the nearest seabed lies on the steepest ray: on the axis, the same range
    # puts the seabed about 2 m too high
    assert _on_truth(dive, maps["lower_edge"]) > 0.5
    assert _on_truth(dive, maps["centre"]) < 0.05


def test_a_bathymetric_sonar_is_mapped_before_an_imaging_one(fls_dive):
    dive, _ = fls_dive
    with DiveLog(dive) as log:
        assert log.topic_for(Role.SONAR) == "/mbes/detections"
        assert set(log.topics_with(Role.SONAR)) == {"/mbes/detections", "/fls/image"}
