"""What a camera sees: in its image, within range, not behind the surface."""

from __future__ import annotations

import numpy as np
import open3d as o3d

from auvpost.io.records import CameraCalibration
from auvpost.photogrammetry.visibility import seen_within


def test_points_behind_an_occluder_out_of_range_or_out_of_view_are_not_seen():
    K = np.array([[100.0, 0, 50], [0, 100.0, 50], [0, 0, 1]])
    cal = CameraCalibration(100, 100, K, np.zeros(5), np.eye(3), np.hstack([K, np.zeros((3, 1))]), "plumb_bob", "cam")
    looking_down = np.eye(4)
    looking_down[:3, :3] = np.diag([1.0, -1.0, -1.0])  # z down, from 4 m above the ground plane z = 0
    looking_down[2, 3] = 4.0
    ground = o3d.geometry.TriangleMesh.create_box(10, 10, 0.01).translate((-5, -5, -0.01))
    roof = o3d.geometry.TriangleMesh.create_box(0.4, 0.4, 0.01).translate((0.6, -0.2, 2.0))  # shades (0.8 ± 0.2, 0)
    surface = ground + roof
    points = np.array([[0.0, 0.0, 0.0],  # straight below: seen
                       [1.6, 0.0, 0.0],  # behind the roof, seen from the camera through it
                       [1.0, 1.0, 0.0],  # in view, 4.24 m away
                       [4.0, 0.0, 0.0],  # outside the image (u = 150)
                       [0.8, 0.0, 2.01]])  # the roof's top: seen
    assert seen_within(points, surface, [looking_down], cal, 5.0).tolist() == [True, False, True, False, True]
    assert seen_within(points, surface, [looking_down], cal, 4.1).tolist() == [True, False, False, False, True]
