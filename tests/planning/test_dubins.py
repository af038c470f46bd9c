"""Dubins paths: they end at the goal pose, never turn tighter than the radius, and are the known optima."""

from __future__ import annotations

import numpy as np
import pytest

from auvpost.planning.check import turn_radii
from auvpost.planning.dubins import route, shortest


def test_random_paths_reach_the_goal_within_the_turn_radius():
    rng = np.random.default_rng(1)
    for _ in range(300):
        q0, q1 = rng.uniform(-30, 30, 3), rng.uniform(-30, 30, 3)
        path = shortest(q0, q1, 4.0)
        pts = path.sample(0.2)
        assert np.hypot(*(pts[-1, :2] - q1[:2])) < 1e-6
        assert abs(np.angle(np.exp(1j * (pts[-1, 2] - q1[2])))) < 1e-6
        assert path.length >= np.hypot(*(q1[:2] - q0[:2])) - 1e-9
        steps = np.hypot(*np.diff(pts[:, :2], axis=0).T)
        assert 0 <= path.length - steps.sum() < 1e-3 * path.length  # chords of the arcs: a little shorter
        assert turn_radii(pts[:, :2]).min() >= 4.0 * 0.999


@pytest.mark.parametrize("radius", [2.0, 5.0])
def test_known_optima(radius):
    assert shortest((0, 0, 0), (10, 0, 0), radius).length == pytest.approx(10)
    # a U-turn onto the parallel line two radii away is one half circle
    assert shortest((0, 0, 0), (0, 2 * radius, np.pi), radius).length == pytest.approx(np.pi * radius)
    # a quarter turn onto the circle's end point
    assert shortest((0, 0, 0), (radius, radius, np.pi / 2), radius).length == pytest.approx(np.pi * radius / 2)


def test_hovering_vehicle_goes_straight():
    pts = route([(0, 0, -5, 0.0), (3, 4, -7, 2.0)], 0.0, 0.5)
    assert np.linalg.norm(pts[-1] - [3, 4, -7]) < 1e-9
    assert np.hypot(*np.diff(pts[:, :2], axis=0).T).sum() == pytest.approx(5.0)
