"""The stereo depth maps that the TSDF fuses (the rig's and motion stereo's), back-projected with the true camera
poses, against the true surface; and the fused mesh's order, which must not change the model."""

from __future__ import annotations

import numpy as np
import open3d as o3d
import pytest

from auvpost.geometry import transform_matrix
from auvpost.io.bag import DiveLog
from auvpost.photogrammetry.config import ReconstructConfig
from auvpost.meshes import clean
from auvpost.photogrammetry.dense import (MotionDepth, PairDepth, _agreeing_left_depth, canonical_order,
                                          combine_depths)
from auvpost.vision.stereo import Rectifier
from tests.conftest import SAMPLE
from tests.helpers import scene_distance, truth_track


@pytest.fixture(scope="module")
def stations():
    """Two consecutive frames of a photo pass (0.6 m apart), rectified, with their true poses (world ← rectified
    left camera), and the rectifier."""
    track = truth_track(SAMPLE)
    with DiveLog(SAMPLE / "dive.mcap") as log:
        left_cal, right_cal, body_from_left, body_from_right = log.stereo_rig()
        rect = Rectifier.from_calibrations(left_cal, right_cal, np.linalg.inv(body_from_right) @ body_from_left)
        frames = list(log.stereo(start=159.9, stop=161))[:2]
    out = []
    for frame in frames:
        pos, quat, _ = track.interpolate(np.array([frame.t]))
        world_from_rect = transform_matrix(pos[0], quat[0]) @ body_from_left @ rect.left_from_rect
        out.append((*rect.rectify(frame.left, frame.right), world_from_rect))
    return rect, out


def _surface_distances(depth: np.ndarray, K: np.ndarray, world_from_view: np.ndarray, distance) -> np.ndarray:
    v, u = np.nonzero(depth)
    z = depth[v, u]
    cam = np.stack([(u - K[0, 2]) / K[0, 0] * z, (v - K[1, 2]) / K[1, 1] * z, z, np.ones_like(z)])
    return distance((world_from_view @ cam)[:3].T)


def test_left_and_right_depth_maps_lie_on_the_true_surface(stations):
    rect, ((left, right, world_from_rect), _) = stations
    distance = scene_distance(SAMPLE)
    views = PairDepth(rect, ReconstructConfig()).views(left, right)
    assert len(views) == 2
    errors = [_surface_distances(depth, rect.K, world_from_rect @ rect_from_view, distance)
              for depth, _, rect_from_view in views]
    # single-view stereo at 3–5 m with a 0.2 m baseline: a few centimetres; a wrong right-camera pose (the
    # baseline's sign, a missing mirror) would put the right map decimetres off
    assert np.median(errors[0]) < 0.03 and np.median(errors[1]) < 0.03
    assert min(len(e) for e in errors) > 0.1 * left.shape[0] * left.shape[1]  # the pair sees the object


def test_motion_stereo_is_finer_than_the_rig_on_the_same_pixels(stations):
    """The 0.6 m between consecutive frames against the rig's 0.2 m: depth σ ∝ z² / baseline."""
    rect, ((left_a, right_a, pose_a), (left_b, _, pose_b)) = stations
    assert 0.5 < np.linalg.norm(pose_b[:3, 3] - pose_a[:3, 3]) < 0.7
    config = ReconstructConfig()
    distance = scene_distance(SAMPLE)
    motion = MotionDepth(rect.K, left_a.shape[1], left_a.shape[0], config)
    depth_a = motion.depth((left_a, pose_a), (left_b, pose_b), nearest=2.0)
    rig = PairDepth(rect, config).views(left_a, right_a)[0][0]
    both = (depth_a > 0) & (rig > 0)
    assert both.sum() > 0.35 * (rig > 0).sum()  # 0.6 m further on, the second station shares ~half the view
    fine = _surface_distances(np.where(both, depth_a, 0), rect.K, pose_a, distance)
    coarse = _surface_distances(np.where(both, rig, 0), rect.K, pose_a, distance)
    assert np.median(fine) < 0.6 * np.median(coarse), (np.median(fine), np.median(coarse))
    # the other way round, the map is in the second station's camera: a wrong resampling out of the re-rectified
    # camera would put it decimetres off
    depth_b = motion.depth((left_b, pose_b), (left_a, pose_a), nearest=2.0)
    assert np.median(_surface_distances(depth_b, rect.K, pose_b, distance)) < 0.015
    assert motion.depth((left_a, pose_a), (left_a, pose_a), nearest=2.0) is None  # no baseline, no motion stereo


def test_combined_depth_is_the_precision_weighted_mean_of_the_estimates_that_agree():
    """Estimates of a known depth map from baselines of 0.2, 0.6 and 1.2 m with σ_z = z² σ_d / (f b); the 1.2 m
    one is wrong by 0.5 m on a tenth of the pixels (a false match), and one pixel has no estimate at all."""
    config, focal = ReconstructConfig(), 450.0
    rng = np.random.default_rng(3)
    truth = rng.uniform(3.0, 5.0, (200, 200))
    estimates = []
    for baseline in (0.2, 0.6, 0.6, 1.2):
        sigma = truth ** 2 * config.sgbm_sigma_disparity / (focal * baseline)
        estimates.append((truth + rng.normal(0.0, 1.0, truth.shape) * sigma, baseline))
    wrong = rng.random(truth.shape) < 0.1
    estimates[-1][0][wrong] += 0.5
    for depth, _ in estimates:
        depth[0, 0] = 0.0
    combined = combine_depths(estimates, focal, config)
    assert combined[0, 0] == 0.0
    error = np.abs(combined - truth)[1:, 1:].ravel()
    # the inverse-variance mean of the four: σ = σ(1.2 m) / √(1 + 2 / 4 + 1 / 36) ≈ 0.81 σ(1.2 m)
    best_single = truth ** 2 * config.sgbm_sigma_disparity / (focal * 1.2)
    assert np.median(error) < 0.9 * np.median(0.6745 * best_single)
    assert (np.abs(combined - truth)[wrong] < 0.1).mean() > 0.99  # the false matches are left out


def test_a_single_cameras_depth_needs_two_views_that_agree():
    """Geometric consistency: a pixel with one estimate only, or with two that disagree, gets no depth; two that
    agree give their inverse-variance mean."""
    config, focal = ReconstructConfig(), 450.0
    truth = np.full((3, 3), 4.0)
    a, b = truth.copy(), truth.copy()
    b[0, :] = 0.0  # row 0: one estimate only
    b[1, :] = 4.5  # row 1: the second view disagrees (0.5 m, far beyond the gate)
    combined = combine_depths([(a, 0.6), (b, 1.2)], focal, config, min_agree=2)
    assert (combined[:2] == 0).all() and np.allclose(combined[2], 4.0)
    assert (combine_depths([(a, 0.6), (b, 1.2)], focal, config)[:2] > 0).all()  # a rig's estimate stands alone


def test_right_map_takes_the_left_depth_of_the_same_points(stations):
    """Where the left image sees the right one's point, the right map carries the left's (here: motion-stereo)
    depth: on the true surface, finer than the rig's own; a wrong column shift would take the depth of other points."""
    rect, ((left_a, right_a, pose_a), (left_b, _, pose_b)) = stations
    config = ReconstructConfig()
    distance = scene_distance(SAMPLE)
    (rig_left, _, _), (rig_right, _, right_from_view) = PairDepth(rect, config).views(left_a, right_a)
    fine_left = MotionDepth(rect.K, left_a.shape[1], left_a.shape[0], config).depth((left_a, pose_a), (left_b, pose_b), 2.0)
    fine_left = np.where(fine_left > 0, fine_left, rig_left)
    right = _agreeing_left_depth(rig_right, fine_left, rect.K[0, 0], rect.baseline, config)
    changed = (right != rig_right) & (right > 0)
    assert changed.sum() > 0.3 * (rig_right > 0).sum()
    pose_right = pose_a @ right_from_view
    after = _surface_distances(np.where(changed, right, 0), rect.K, pose_right, distance)
    before = _surface_distances(np.where(changed, rig_right, 0), rect.K, pose_right, distance)
    assert np.median(after) < 0.7 * np.median(before), (np.median(after), np.median(before))


def _shuffled(mesh: o3d.geometry.TriangleMesh, seed: int) -> o3d.geometry.TriangleMesh:
    """The same surface with its vertices and triangles listed in another order (as another fusion run gives)."""
    rng = np.random.default_rng(seed)
    vertices, triangles = np.asarray(mesh.vertices), np.asarray(mesh.triangles)
    order = rng.permutation(len(vertices))
    triangles = np.argsort(order)[triangles][rng.permutation(len(triangles))]
    return o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(vertices[order]), o3d.utility.Vector3iVector(triangles))


def test_the_same_fused_surface_in_any_order_gives_the_same_model():
    surface = o3d.geometry.TriangleMesh.create_sphere(radius=1.0, resolution=40)
    models = [clean(canonical_order(_shuffled(surface, seed)), 500) for seed in (1, 2)]
    assert np.array_equal(np.asarray(models[0].vertices), np.asarray(models[1].vertices))
    assert np.array_equal(np.asarray(models[0].triangles), np.asarray(models[1].triangles))
    # the order changes nothing but the listing: the same surface, facing the same way
    normals = np.asarray(models[0].vertex_normals)
    assert (np.sum(normals * np.asarray(models[0].vertices), axis=1) > 0).all()
