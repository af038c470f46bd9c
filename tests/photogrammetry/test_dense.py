"""The stereo depth maps that the TSDF fuses, back-projected with the true camera poses, against the true surface."""

from __future__ import annotations

import numpy as np

from auvpost.geometry import transform_matrix
from auvpost.io.bag import DiveLog
from auvpost.photogrammetry.config import ReconstructConfig
from auvpost.photogrammetry.dense import PairDepth
from auvpost.vision.stereo import Rectifier
from tests.conftest import SAMPLE
from tests.helpers import scene_distance, truth_track


def test_left_and_right_depth_maps_lie_on_the_true_surface():
    distance = scene_distance(SAMPLE)
    track = truth_track(SAMPLE)
    with DiveLog(SAMPLE / "dive.mcap") as log:
        left_cal, right_cal, body_from_left, body_from_right = log.stereo_rig()
        rect = Rectifier.from_calibrations(left_cal, right_cal, np.linalg.inv(body_from_right) @ body_from_left)
        depths = PairDepth(rect, left_cal.width, left_cal.height, ReconstructConfig())
        frame = next(iter(log.stereo(start=160, stop=161)))
    pos, quat, _ = track.interpolate(np.array([frame.t]))
    world_from_rect = transform_matrix(pos[0], quat[0]) @ body_from_left @ rect.left_from_rect
    views = depths.views(*rect.rectify(frame.left, frame.right))
    assert len(views) == 2
    k = rect.K
    medians, valid = [], []
    for depth, _, rect_from_view in views:
        v, u = np.nonzero(depth)
        z = depth[v, u]
        cam = np.stack([(u - k[0, 2]) / k[0, 0] * z, (v - k[1, 2]) / k[1, 1] * z, z, np.ones_like(z)])
        world = (world_from_rect @ rect_from_view @ cam)[:3].T
        medians.append(np.median(distance(world)))
        valid.append(len(z))
    # single-view stereo at 3–5 m with a 0.2 m baseline: a few centimetres; a wrong right-camera pose (the
    # baseline's sign, a missing mirror) would put the right map decimetres off
    assert medians[0] < 0.03 and medians[1] < 0.03, medians
    assert min(valid) > 0.1 * left_cal.width * left_cal.height  # this pair sees the object within max_depth
