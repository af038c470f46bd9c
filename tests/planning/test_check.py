"""The mission validator flags every kind of violation, and only violations."""

from __future__ import annotations

import numpy as np
from shapely.geometry import Polygon

from auvpost.mapping.terrain import Grid
from auvpost.planning.check import check_mission
from auvpost.planning.config import PlanConfig
from auvpost.planning.dubins import route
from auvpost.planning.environment import Environment
from auvpost.planning.mission import Mission, MissionElement, Motion


def _env(forbidden=()) -> Environment:
    """Flat seabed at z = −40 (0.5 m grid) and a 1 m post of occupied voxels at (10, 0) up to z = −35."""
    res = 0.1
    zs = np.arange(-40.0, -35.0, res) + res / 2
    post = np.array([[10.0 + dx, dy, z] for dx in (-0.05, 0.05) for dy in (-0.05, 0.05) for z in zs])
    ground = Grid(np.full((100, 100), -40.0), -25.0, -25.0, 0.5)
    ground.values[48:52, 68:72] = -35.0
    return Environment("map", res, post, ground, list(forbidden))


def _mission(path) -> Mission:
    return Mission("survey", "map", [MissionElement(Motion.TRACK, np.asarray(path, float))], 1.0)


def test_a_clean_path_passes():
    cfg = PlanConfig()
    m = _mission(route([(0, -10, -30, 0.0), (20, -10, -30, 0.0)], 4.0, 0.25))
    r = check_mission(m, _env(), cfg)
    assert r.ok, r.violations
    assert r.min_clearance_m > 9 and r.min_altitude_m > 9


def test_each_violation_is_caught():
    cfg = PlanConfig()
    past_the_post = _mission(route([(0, 0, -36, 0.0), (20, 0, -36, 0.0)], 4.0, 0.25))
    assert {"clearance", "altitude"} <= set(check_mission(past_the_post, _env(), cfg).violations)
    too_deep = _mission([[0, -10, -301.0], [5, -10, -301.0]])
    assert "max_depth" in check_mission(too_deep, _env(), cfg).violations
    sharp = _mission([[0, -10, -30.0], [5, -10, -30.0], [5, -5, -30.0]])
    assert "turn_radius" in check_mission(sharp, _env(), cfg).violations
    zone = Polygon([(4, -12), (6, -12), (6, -8), (4, -8)])
    through = _mission(route([(0, -10, -30, 0.0), (20, -10, -30, 0.0)], 4.0, 0.25))
    assert set(check_mission(through, _env([zone]), cfg).violations) == {"forbidden_zone"}


def test_a_tight_arc_fails_and_a_wide_one_passes():
    cfg = PlanConfig()
    for radius, ok in ((3.0, False), (4.0, True)):
        a = np.linspace(0, np.pi, 200)
        arc = np.column_stack([radius * np.sin(a), -10 + radius * (1 - np.cos(a)), np.full_like(a, -30.0)])
        assert check_mission(_mission(np.round(arc, 3)), _env(), cfg).ok is ok
