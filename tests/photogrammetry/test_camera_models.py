"""Calibrations reach COLMAP as calibrated: each ROS distortion model maps to the COLMAP model that holds all its
coefficients, and COLMAP's projection of known points equals OpenCV's with the original coefficients."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from auvpost.io.records import CameraCalibration
from auvpost.photogrammetry.errors import ReconstructionError
from auvpost.photogrammetry.sfm import calibration_of_camera, colmap_camera

K = np.array([[610.0, 0.0, 322.5], [0.0, 605.0, 238.0], [0.0, 0.0, 1.0]])
CASES = {  # distortion model, D (ROS order), the COLMAP model expected
    "plumb_bob, k3 = 0": ("plumb_bob", [-0.21, 0.07, 0.0011, -0.0007, 0.0], "OPENCV"),
    "plumb_bob with k3": ("plumb_bob", [-0.21, 0.07, 0.0011, -0.0007, -0.012], "FULL_OPENCV"),
    "plumb_bob, k1 k2 only": ("plumb_bob", [-0.05, 0.01], "OPENCV"),
    "rational_polynomial": ("rational_polynomial", [0.4, -0.1, 0.0008, 0.0004, 0.02, 0.75, -0.05, 0.06], "FULL_OPENCV"),
    "equidistant": ("equidistant", [0.05, -0.01, 0.004, -0.001], "OPENCV_FISHEYE"),
}


def _calibration(model: str, d: list[float]) -> CameraCalibration:
    return CameraCalibration(640, 480, K, np.array(d), np.eye(3), np.hstack([K, np.zeros((3, 1))]), model, "camera")


def _points() -> np.ndarray:
    """Points in front of the camera filling the image out to its corners, where distortion is largest."""
    u, v = np.meshgrid(np.linspace(0, 640, 9), np.linspace(0, 480, 7))
    rays = np.linalg.inv(K) @ np.stack([u.ravel(), v.ravel(), np.ones(u.size)])
    return (rays / np.linalg.norm(rays, axis=0) * np.linspace(1.0, 6.0, u.size)).T


@pytest.mark.parametrize("case", list(CASES))
def test_colmap_projects_known_points_as_opencv_does(case):
    model, d, expected = CASES[case]
    cal = _calibration(model, d)
    camera = colmap_camera(cal)
    assert str(camera.model).endswith(expected)
    pts = _points()
    rvec = tvec = np.zeros(3)
    if model == "equidistant":
        want, _ = cv2.fisheye.projectPoints(pts.reshape(-1, 1, 3), rvec, tvec, K, np.array(d))
    else:
        want, _ = cv2.projectPoints(pts, rvec, tvec, K, np.pad(d, (0, max(0, 5 - len(d)))))  # [k1 k2] is k1 k2 0 0 0
    got = camera.img_from_cam(pts)
    np.testing.assert_allclose(got, want.reshape(-1, 2), atol=1e-6)  # px
    back = calibration_of_camera(camera)  # and back, with the same coefficients
    assert back.distortion_model == model
    np.testing.assert_allclose(back.D[:len(d)], d, atol=1e-12)
    assert not np.any(back.D[len(d):])


def test_coefficients_are_never_dropped():
    with pytest.raises(ReconstructionError, match="8 distortion coefficients for equidistant"):
        colmap_camera(_calibration("equidistant", [0.1, 0.01, 0.0, 0.0, 0.2, 0.0, 0.0, 0.0]))
    with pytest.raises(ReconstructionError, match="not supported"):
        colmap_camera(_calibration("division", [0.1]))


@pytest.mark.parametrize("model, params, d", [("SIMPLE_RADIAL", [500.0, 320.0, 240.0, -0.08], [-0.08, 0, 0, 0, 0]),
                                              ("RADIAL", [500.0, 320.0, 240.0, -0.08, 0.01], [-0.08, 0.01, 0, 0, 0]),
                                              ("PINHOLE", [500.0, 505.0, 320.0, 240.0], [0, 0, 0, 0, 0])])
def test_a_self_calibrated_camera_projects_as_its_calibration(model, params, d):
    """A folder without calibration: COLMAP's own camera, read back, projects as COLMAP does (OpenCV's k1, k2)."""
    import pycolmap

    camera = pycolmap.Camera(model=model, width=640, height=480, params=params)
    cal = calibration_of_camera(camera)
    np.testing.assert_allclose(cal.D, d)
    pts = _points()
    want, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), cal.K, cal.D)
    np.testing.assert_allclose(camera.img_from_cam(pts), want.reshape(-1, 2), atol=1e-6)
