"""The accuracy measures of a model against the truth (photogrammetry.metrics)."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from auvpost.meshes import placement_error


def test_placement_error_is_how_far_the_alignment_moves_the_model():
    rng = np.random.default_rng(0)
    vertices = rng.uniform(-2, 2, (500, 3))
    shift = np.eye(4)
    shift[:3, 3] = [0.3, -0.4, 0.0]
    assert placement_error(vertices, shift) == {"placement_error_m": 0.5, "placement_error_deg": 0.0}
    turn = np.eye(4)
    turn[:3, :3] = 1.01 * Rotation.from_euler("z", 2.0, degrees=True).as_matrix()  # a similarity: scale taken out
    got = placement_error(vertices, turn)
    assert abs(got["placement_error_deg"] - 2.0) < 1e-3
    want = np.sqrt(np.mean(np.sum((vertices @ turn[:3, :3].T - vertices) ** 2, axis=1)))
    assert abs(got["placement_error_m"] - want) < 1e-4
