"""The coverage audit of the sample dive, against a brute-force visibility count by Open3D ray casting."""

from __future__ import annotations

import json

import numpy as np
import open3d as o3d
import pytest

from auvpost.config import Config
from auvpost.io.bag import DiveLog
from auvpost.io.records import Role
from auvpost.mapping.store import load_map
from auvpost.planning.coverage import (SELF_OCCLUSION, Occupancy, OccupiedVoxels, audit_object, dive_cameras,
                                       view_counts)
from tests.conftest import SAMPLE
from tests.helpers import run_cli


@pytest.fixture(scope="module")
def sample_ws(tmp_path_factory):
    ws = tmp_path_factory.mktemp("sample_ws")
    assert run_cli("map", SAMPLE, "--out", ws).exit_code == 0
    return ws


def _brute_force_counts(points, normals, cams, occupancy: Occupancy, cfg) -> np.ndarray:
    """Per camera and point: in the image, in range, within the incidence angle, and no occupied voxel cube hit
    before the point (less the same self-occlusion allowance), by ray casting against one box per voxel."""
    s = cfg.sensors
    occ = np.argwhere(occupancy.grid)
    res = occupancy.resolution
    corners = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)], float) * res
    lo = occupancy.origin + occ * res
    verts = (lo[:, None, :] + corners[None]).reshape(-1, 3)
    box = np.asarray(o3d.geometry.TriangleMesh.create_box(1, 1, 1).triangles)
    order = {tuple(v): n for n, v in enumerate(np.asarray(o3d.geometry.TriangleMesh.create_box(1, 1, 1).vertices).astype(int))}
    remap = np.array([order[tuple(c.astype(int))] for c in corners / res])
    inverse = np.argsort(remap)
    tris = (inverse[box][None] + 8 * np.arange(len(occ))[:, None, None]).reshape(-1, 3)
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(verts.astype(np.float32)), o3d.core.Tensor(tris.astype(np.uint32)))
    counts = np.zeros(len(points), int)
    cos_max = np.cos(np.deg2rad(s.camera_max_incidence_deg))
    for rot, c in zip(cams.rotations, cams.centres):
        v = points - c
        dist = np.linalg.norm(v, axis=1)
        local = v @ rot
        z = local[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            u = cams.K[0, 0] * local[:, 0] / z + cams.K[0, 2]
            w = cams.K[1, 1] * local[:, 1] / z + cams.K[1, 2]
        cand = ((dist >= s.camera_min_range) & (dist <= s.camera_max_range) & (z > 0) & (u >= 0) & (u < cams.width)
                & (w >= 0) & (w < cams.height) & (np.abs((normals * v).sum(1)) / dist >= cos_max))
        idx = np.flatnonzero(cand)
        if len(idx) == 0:
            continue
        rays = np.hstack([np.broadcast_to(c, (len(idx), 3)), v[idx] / dist[idx, None]]).astype(np.float32)
        t = scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy()
        counts[idx[t >= dist[idx] - SELF_OCCLUSION * res]] += 1
    return counts


@pytest.fixture(scope="module")
def audit_inputs(sample_ws):
    vm, _ = load_map(sample_ws / "map" / "voxels.npz")
    det = json.loads((sample_ws / "map" / "detections.json").read_text())["detections"][0]
    with DiveLog(SAMPLE / "dive.mcap") as log:
        cams = dive_cameras(log)
        images = sum(t.count for t in log.topics() if t.name == log.topic_for(Role.STEREO_LEFT))
    return OccupiedVoxels.of(vm), np.array(det["bbox_min"]), np.array(det["bbox_max"]), cams, images


def test_audit_agrees_with_brute_force_visibility(audit_inputs):
    cfg = Config().plan
    occupied, bmin, bmax, cams, images = audit_inputs
    stats, surface, counts = audit_object(occupied, cams, bmin, bmax, cfg)
    reach = cfg.sensors.camera_max_range
    occupancy = Occupancy.around(occupied, np.minimum(bmin - cfg.audit.margin, bmin - reach), bmax + reach)
    brute = _brute_force_counts(surface.points, surface.normals, cams, occupancy, cfg)
    assert stats["surface_points"] > 1000 and stats["images"] == images
    seen, seen_brute = (counts >= 1).mean(), (brute >= 1).mean()
    enough, enough_brute = (counts >= 3).mean(), (brute >= 3).mean()
    assert abs(seen - seen_brute) <= 0.02 and abs(enough - enough_brute) <= 0.02, (seen, seen_brute, enough, enough_brute)
    assert abs(counts.sum() - brute.sum()) <= 0.02 * brute.sum()
    assert 0.3 < seen < 1.0  # the photo passes saw much of the manifold, not all of it: the audit has gaps to show
    assert stats["gaps"] and all(g["points"] >= 10 for g in stats["gaps"])


def test_coverage_command_and_photo_of_a_gap(sample_ws):
    result = run_cli("plan", "coverage", SAMPLE, sample_ws)
    assert result.exit_code == 0, result.stderr
    data = json.loads((sample_ws / "plan" / "coverage" / "coverage.json").read_text())
    gaps = data["objects"]["manifold_1"]["gaps"]
    result = run_cli("plan", "photo", sample_ws, "--object", "manifold_1", "--gap", gaps[0]["id"])
    assert result.exit_code == 0, result.stderr
    s = json.loads((sample_ws / "plan" / f"photo_manifold_1_{gaps[0]['id']}" / "summary.json").read_text())
    assert s["check"]["ok"] and s["gap"] == gaps[0]["id"]
    result = run_cli("plan", "scan", sample_ws, "--object", "manifold_1", "--gap", gaps[0]["id"])
    assert result.exit_code == 0, result.stderr
    s = json.loads((sample_ws / "plan" / f"scan_manifold_1_{gaps[0]['id']}" / "summary.json").read_text())
    assert s["check"]["ok"] and s["views"] >= 1


def test_occlusion_matters(audit_inputs):
    """The same audit with nothing in the way counts more views: the occlusion test is exercised."""
    cfg = Config().plan
    occupied, bmin, bmax, cams, _ = audit_inputs
    _, surface, counts = audit_object(occupied, cams, bmin, bmax, cfg)
    empty = Occupancy(np.zeros((1, 1, 1), bool), np.zeros(3), occupied.resolution)
    assert view_counts(surface, cams, empty, cfg).sum() > 1.1 * counts.sum()
