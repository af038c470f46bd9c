"""The image selection by object: a frame is kept when it sees any part of the object's box within reach."""

import numpy as np

from auvpost.io.records import CameraCalibration
from auvpost.photogrammetry.images import _grid, _sees_any

K = np.array([[457.0, 0, 320], [0, 457.0, 240], [0, 0, 1]])
CAL = CameraCalibration(640, 480, K, np.zeros(5), np.eye(3), np.hstack([K, np.zeros((3, 1))]), "plumb_bob", "cam")
BOX = (np.array([0.0, 0.0, 0.0]), np.array([8.0, 2.0, 1.5]))  # a long object on the seabed
POINTS = _grid(*BOX)


def _looking_down(x: float, y: float, z: float) -> np.ndarray:
    """world ← camera: the optical axis down (camera z = world −z)."""
    pose = np.eye(4)
    pose[:3, :3] = np.diag([1.0, -1.0, -1.0])
    pose[:3, 3] = (x, y, z)
    return pose


def test_a_frame_over_one_end_of_the_object_is_kept():
    # over the box's end, 3 m above its top: the centre (4 m away along x) is out of the image, the end in it
    pose = _looking_down(-1.0, 1.0, 4.5)
    centre = np.linalg.inv(pose) @ np.append((BOX[0] + BOX[1]) / 2, 1.0)
    assert abs(K[0, 0] * centre[0] / centre[2]) > 320  # the old rule (the centre in view) would drop it
    assert _sees_any(pose, CAL, POINTS, reach=5.0)


def test_frames_that_see_none_of_it_within_reach_are_left_out():
    assert not _sees_any(_looking_down(-6.0, 1.0, 4.5), CAL, POINTS, reach=5.0)  # the box beside the image
    assert not _sees_any(_looking_down(4.0, 1.0, 12.0), CAL, POINTS, reach=5.0)  # in view, but 10.5 m off
    up = _looking_down(4.0, 1.0, 4.5)
    up[:3, :3] = np.eye(3)  # over the box, looking up, away from it
    assert not _sees_any(up, CAL, POINTS, reach=5.0)
