"""World rays of sonar beams: the pose kernel against the project's rotation formula."""

from __future__ import annotations

import numpy as np

from auvpost.geometry import quat_to_matrix
from auvpost.mapping.rays import _world_rays


def test_world_rays_rotate_as_quat_to_matrix():
    rng = np.random.default_rng(1)
    quat = rng.normal(size=(200, 4))
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    pos, directions, lengths = rng.normal(size=(200, 3)), rng.normal(size=(200, 3)), rng.uniform(0.5, 30.0, 200)
    lever = np.array([0.3, -0.1, 0.2])
    origins, ends = _world_rays(pos, quat, lever, directions, lengths)
    rot = quat_to_matrix(quat)
    np.testing.assert_allclose(origins, pos + rot @ lever, atol=1e-12)
    np.testing.assert_allclose(ends, origins + np.einsum("nij,nj->ni", rot, directions) * lengths[:, None], atol=1e-11)
