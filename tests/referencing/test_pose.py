"""The rigid fit: exact on clean data, weighted by the stereo covariances, its covariance checked by Monte Carlo."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from auvpost.referencing.errors import ReferencingError
from auvpost.referencing.pose import fit_rigid


def _stereo_cov(points: np.ndarray, f: float = 1000.0, b: float = 0.1, disparity_sigma: float = 0.35) -> np.ndarray:
    """Covariances elongated along each point's viewing ray: σ_z = z² / (f b) σ_d, lateral σ = z / f σ_px."""
    out = []
    for p in points:
        z = np.linalg.norm(p)
        ray = p / z
        a = np.cross(ray, [1.0, 0, 0])
        a /= np.linalg.norm(a)
        basis = np.column_stack([ray, a, np.cross(ray, a)])
        s = np.diag([(z * z / (f * b) * disparity_sigma) ** 2, (z / f * 0.3) ** 2, (z / f * 0.3) ** 2])
        out.append(basis @ s @ basis.T)
    return np.array(out)


def test_exact_on_clean_data():
    rng = np.random.default_rng(0)
    model = rng.uniform(-1, 1, (8, 3))
    rot = Rotation.random(random_state=rng).as_matrix()
    t = np.array([0.5, -1.0, 3.0])
    cloud = (model - t) @ rot  # model = R cloud + t
    pose = fit_rigid(model, cloud)
    np.testing.assert_allclose(pose.R, rot, atol=1e-10)
    np.testing.assert_allclose(pose.t, t, atol=1e-10)


def test_degenerate_sets_are_rejected():
    with pytest.raises(ReferencingError, match="at least 3"):
        fit_rigid(np.zeros((2, 3)), np.zeros((2, 3)))
    line = np.column_stack([np.linspace(0, 1, 5), np.zeros(5), np.zeros(5)])
    with pytest.raises(ReferencingError, match="collinear"):
        fit_rigid(line, line + 1e-6)


def test_weighted_fit_beats_plain_kabsch_and_its_covariance_matches_monte_carlo():
    rng = np.random.default_rng(1)
    model = rng.uniform(-0.8, 0.8, (10, 3))
    rot = Rotation.from_euler("xyz", [170, 5, 30], degrees=True).as_matrix()
    t = np.array([0.2, 0.1, 2.5])
    cloud_true = (model - t) @ rot + np.array([0, 0, 3.0]) - np.array([0, 0, 3.0])
    cloud_true[:, 2] += 3.0 - cloud_true[:, 2].mean()  # the object 3 m in front of the camera
    model = cloud_true @ rot.T + t
    cov = _stereo_cov(cloud_true)
    chol = np.linalg.cholesky(cov)
    ts, rs, plain = [], [], []
    for _ in range(2000):
        noisy = cloud_true + np.einsum("kab,kb->ka", chol, rng.normal(size=cloud_true.shape))
        pose = fit_rigid(model, noisy, cov)
        ts.append(pose.t)
        rs.append(Rotation.from_matrix(pose.R @ rot.T).as_rotvec())
        plain.append(fit_rigid(model, noisy).t)
    ts, rs, plain = np.array(ts), np.array(rs), np.array(plain)
    predicted = fit_rigid(model, cloud_true, cov).cov
    observed = np.cov(np.hstack([rs, ts]).T)
    np.testing.assert_allclose(np.sqrt(np.diag(observed)), np.sqrt(np.diag(predicted)), rtol=0.2)
    err_weighted = np.linalg.norm(ts - t, axis=1).mean()
    err_plain = np.linalg.norm(plain - t, axis=1).mean()
    assert err_weighted < err_plain


def test_image_turn_follows_the_object_in_the_image():
    """A camera turned by θ about its optical axis sees the object's axes turned by −θ; a camera looking along the
    object's x axis aligns patches with its y axis instead."""
    from auvpost.referencing.frame import image_turn

    for theta in (0.0, 0.4, -1.2, 2.9):
        assert abs(image_turn(Rotation.from_euler("z", theta).as_matrix()) + theta) < 1e-9
    along_x = Rotation.from_euler("y", np.pi / 2).as_matrix()  # camera z = object x
    turned = Rotation.from_euler("y", np.pi / 2).as_matrix() @ Rotation.from_euler("z", 0.3).as_matrix()
    assert abs((image_turn(turned) - image_turn(along_x)) + 0.3) < 1e-9
