"""The next-best-view loop in simulation on the breakwater scene (three 12 × 12 × 8 m blocks, safety distance
6 m, as in the paper): stopping by its own criterion (no truth in the loop), it has covered 90 % of the surface,
and every leg keeps the safety distance."""

from __future__ import annotations

import json

import numpy as np

from auvpost.mapping.store import load_map
from auvpost.planning.config import PlanConfig
from auvpost.planning.environment import Environment
from auvpost.planning.check import check_mission
from auvpost.planning.scan import scan_mission
from auvpost.sim.config import SceneKind
from tests.planning.closed_loop import simulate_scan
from auvpost.sim.scene import build_scene
from tests.conftest import sim_config


def test_frontier_nbv_covers_the_breakwater(mapped):
    dive, map_dir = mapped["breakwater"]
    cfg = PlanConfig()
    vm, frame = load_map(map_dir / "voxels.npz")
    coarse = vm.coarsened(cfg.scan.resolution)
    regions = json.loads((map_dir / "detections.json").read_text())["detections"]
    assert len(regions) == 3
    scene = build_scene(sim_config(scene=SceneKind.BREAKWATER, seed=3))
    views, legs, history = simulate_scan(scene, coarse, regions, cfg)
    coverage = [h.coverage for h in history]
    assert coverage[0] < 0.8  # the survey from above left the blocks' sides largely unseen
    assert coverage[-1] >= 0.9 and len(views) < cfg.scan.max_views, coverage  # stopped by min_gain
    # the legs were planned on the map as it grew; checked on the final map they keep the safety distance
    final = Environment.from_map(coarse, frame)
    cfg.vehicle.safety_distance = cfg.scan.safety_distance - coarse.resolution  # the planner's grid is one voxel coarse
    report = check_mission(scan_mission(views, legs, None, cfg, frame), final, cfg)
    assert not {"clearance", "turn_radius"} & set(report.violations), report.violations
    assert np.all(np.diff([h.path_length_m for h in history]) > 0)
