"""Survey meanders: full coverage of the polygon with the fewest tracks a meander can have, around forbidden zones."""

from __future__ import annotations

import numpy as np
import pytest
from shapely import affinity
from shapely.geometry import Polygon

from auvpost.planning.check import check_mission
from auvpost.planning.config import PlanConfig
from auvpost.planning.environment import Environment
from auvpost.planning.mission import Motion
from auvpost.planning.survey import plan_survey, survey_coverage, swath_width, track_count


def _fewest_tracks(polygon: Polygon, width: float, spacing: float) -> int:
    """Brute force over track directions every 0.5°."""
    return min(track_count(polygon, a, width, spacing) for a in np.deg2rad(np.arange(0, 180, 0.5)))


@pytest.mark.parametrize("rotation", [0.0, 30.0, 73.0])
@pytest.mark.parametrize("shape", ["rectangle", "trapezoid", "L"])
def test_meander_covers_the_polygon_with_the_fewest_turns(shape, rotation):
    cfg = PlanConfig()
    poly = {"rectangle": Polygon([(0, 0), (120, 0), (120, 50), (0, 50)]),
            "trapezoid": Polygon([(0, 0), (90, 0), (70, 60), (10, 60)]),
            "L": Polygon([(0, 0), (80, 0), (80, 30), (30, 30), (30, 70), (0, 70)])}[shape]
    poly = affinity.rotate(poly, rotation, origin=(0, 0))
    m = plan_survey(poly, config=cfg, z=-30.0, start=np.array([-10.0, -10.0]), finish=np.array([-10.0, -10.0]))
    width = swath_width(cfg)
    assert survey_coverage(m, poly, [], width, step=0.5) >= 0.99
    spacing = width * (1 - cfg.survey.overlap)
    tracks = [e for e in m.elements if e.motion is Motion.TRACK]
    if shape != "L":  # a convex polygon: one track per line, as few lines as any direction gives
        assert len(tracks) == _fewest_tracks(poly, width, spacing)
    env = Environment.empty()
    assert check_mission(m, env, cfg).ok


def test_tracks_avoid_a_forbidden_zone_and_still_cover_the_rest():
    cfg = PlanConfig()
    cfg.survey.altitude = 4.0
    poly = Polygon([(0, 0), (80, 0), (80, 60), (0, 60)])
    zone = Polygon([(30, 20), (45, 20), (45, 35), (30, 35)])
    m = plan_survey(poly, config=cfg, z=-30.0, start=np.array([-5.0, -5.0]), finish=np.array([85.0, 65.0]), forbidden=[zone])
    env = Environment.empty([zone])
    report = check_mission(m, env, cfg)
    assert report.ok, report.violations
    # what the swaths miss is the ring the vehicle must keep clear for its safety distance and turns
    reach = zone.buffer(cfg.vehicle.safety_distance + 3 * cfg.vehicle.turn_radius + swath_width(cfg))
    assert survey_coverage(m, poly.difference(reach), [], swath_width(cfg)) >= 0.99
    # the validator is independent: the same tracks fail once the zone is bigger than the plan knew
    bigger = Environment.empty([zone.buffer(8.0)])
    assert "forbidden_zone" in check_mission(m, bigger, cfg).violations
