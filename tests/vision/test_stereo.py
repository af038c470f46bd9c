"""Sparse stereo: the triangulation's covariance against Monte Carlo, and the matcher on the simulator's images
against the true disparities of the object's characteristic points."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from auvpost.geometry import quat_to_matrix
from auvpost.io.bag import DiveLog
from auvpost.io.truth import load_trajectory
import cv2

from auvpost.vision.stereo import Rectifier, StereoSettings, metric_patches, stereo_cloud, triangulate

SAMPLE = Path(__file__).resolve().parents[2] / "sample_data" / "manifold"
K = np.array([[457.0, 0, 320], [0, 457.0, 240], [0, 0, 1]])  # the simulator's camera


def test_triangulation_covariance_matches_monte_carlo():
    rng = np.random.default_rng(0)
    b, s_px, s_d = 0.2, 0.3, 0.25
    for point in ([0.4, -0.3, 2.0], [-1.0, 0.5, 4.5], [0.2, 0.9, 6.0]):
        x, y, z = point
        u, v, d = K[0, 0] * x / z + K[0, 2], K[1, 1] * y / z + K[1, 2], K[0, 0] * b / z
        n = 20000
        left = np.column_stack([u + rng.normal(0, s_px, n), v + rng.normal(0, s_px, n)])
        right = np.column_stack([left[:, 0] - (d + rng.normal(0, s_d, n)), left[:, 1]])
        cloud = triangulate(left, right, K, b, s_px, s_d)
        observed = np.cov(cloud.points.T)
        predicted = triangulate(np.array([[u, v]]), np.array([[u - d, v]]), K, b, s_px, s_d).cov[0]
        np.testing.assert_allclose(cloud.points.mean(0), point, atol=0.02 * z)
        # σ along the principal axes of the prediction, within 20 %
        w, vec = np.linalg.eigh(predicted)
        spread = np.sqrt(np.einsum("ai,ab,bi->i", vec, observed, vec))
        np.testing.assert_allclose(spread, np.sqrt(w), rtol=0.2)


def test_matched_corners_have_the_true_disparity_of_the_cps():
    """On the sample dive's stereo pairs: corners at the true CPs' images carry the true disparity within the
    error model (σ_disparity), and the rig's baseline is read from the CameraInfos."""
    s = StereoSettings()
    truth = load_trajectory(SAMPLE / "truth" / "trajectory.csv")
    obj = json.loads((SAMPLE / "truth" / "objects.json").read_text())["objects"][0]
    cps = np.unique(np.concatenate([np.array(list(p.values())) for p in obj["cp_sets_world"].values()]), axis=0)
    errors = []
    with DiveLog(SAMPLE / "dive.mcap") as log:
        left, right = log.calibrations()
        rect = Rectifier.from_calibrations(left, right)
        assert abs(rect.baseline - 0.2) < 1e-9
        body_from_left = log.tf_tree().lookup(log.options.body_frame, left.frame_id)
        for frame in log.stereo(start=161.0, stop=164.0):
            pos, quat, _ = truth.interpolate(np.array([frame.t]))
            r_wc = quat_to_matrix(quat[0]) @ body_from_left[:3, :3]
            c = pos[0] + quat_to_matrix(quat[0]) @ body_from_left[:3, 3]
            cam = (cps - c) @ r_wc
            cam = cam[cam[:, 2] > 0.5]
            px = cam[:, :2] / cam[:, 2:] * rect.K[0, 0] + rect.K[:2, 2]
            true_d = rect.K[0, 0] * rect.baseline / cam[:, 2]
            cloud = stereo_cloud(frame.left, frame.right, rect, s)
            for p, d in zip(px, true_d):
                near = np.linalg.norm(cloud.left_px - p, axis=1)
                if len(near) and near.min() < 1.0:
                    errors.append(cloud.disparity[np.argmin(near)] - d)
    errors = np.abs(np.array(errors))
    assert len(errors) >= 15
    assert np.median(errors) < s.sigma_disparity  # median |error| of a Gaussian is 0.67 σ
    assert np.mean(errors < 3 * s.sigma_disparity) >= 0.9


def test_metric_patches_match_across_range_and_heading():
    """A texture seen nearer (1.6 × larger) and turned by 35°: the patches of the same spots correlate when sampled
    at the scaled spacing and turned grid; other spots do not."""
    rng = np.random.default_rng(3)
    base = cv2.GaussianBlur(rng.uniform(0, 255, (400, 400)).astype(np.float32), (0, 0), 2.0)
    alpha, scale, c = np.deg2rad(35.0), 1.6, np.array([200.0, 200.0])
    fwd = scale * np.array([[np.cos(alpha), -np.sin(alpha)], [np.sin(alpha), np.cos(alpha)]])  # base → view
    inv = np.linalg.inv(fwd)
    seen = cv2.warpAffine(base, np.hstack([inv, (c - inv @ c)[:, None]]), (400, 400),
                          flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP)
    spots = np.array([[180.0, 210.0], [230.0, 170.0], [160.0, 160.0], [215.0, 235.0]])
    a = metric_patches(base, spots, np.full(len(spots), 2.0), 0.0, 9)
    b = metric_patches(seen, c + (spots - c) @ fwd.T, np.full(len(spots), 2.0 * scale), alpha, 9)
    ncc = a @ b.T
    assert np.all(np.diag(ncc) > 0.9)
    assert np.all(ncc[~np.eye(len(spots), dtype=bool)] < 0.5)
    unturned = metric_patches(seen, c + (spots - c) @ fwd.T, np.full(len(spots), 2.0 * scale), 0.0, 9)
    assert np.median(np.sum(a * unturned, axis=1)) < 0.7  # the turn is what makes them match
