"""Next-best-view scanning in simulation on the breakwater scene (three 12 × 12 × 8 m blocks, safety distance 6 m,
as in the paper's simulation): surface coverage at fixed budgets of views and of path length, auvpost's NBV
planner against two baselines, over five seeds, each view really scanned against the true scene.

    .venv/bin/python benchmarks/bench_nbv.py

Per seed (3–7: the blocks' places and headings and the seabed vary with it), the start map is the one
`auvpost map` builds from a simulated MBES survey of the scene (from above at 15 m altitude, so the blocks' sides
are mostly unseen). Planners, each from that map and stopping by its own criterion (no truth in the loop):
- nbv: `plan scan`'s defaults (views sampled first in the band 2 m beyond the safety distance, w_d 0.4, w_f 0.5,
  w_ct 0.1), which stop when no view, in the band or anywhere, would reveal a tenth of what the first one would;
- frontier: the defaults without the contour term (w_f 0.6, w_ct 0);
- nbv_region: the defaults before the band (views sampled over the whole region, w_d 0.1, w_f 0.8, w_ct 0.1);
- orbit: around each block in turn, a circle at the safety distance from its corners at mid-height, a view every
  45° looking at the block's centre (views nearer than the safety distance to another block's box dropped; its
  legs are not checked against the other blocks, which only favours it).
Coverage: the share of the blocks' visible surface within one voxel of an occupied voxel. Prints per planner and
seed the coverage at 10 views and at 300 m of path, their means, and the last line nbv_coverage_at_300m=X (goal
≥ 0.9, and above both baselines).
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from auvpost.config import overlay  # noqa: E402
from auvpost.mapping.store import load_map  # noqa: E402
from auvpost.planning.config import PlanConfig  # noqa: E402
from auvpost.planning.scan import View, scan_setup  # noqa: E402
from auvpost.sim.config import SceneKind, SimConfig  # noqa: E402
from auvpost.sim.scanner import object_surface_samples  # noqa: E402
from auvpost.sim.scene import build_scene  # noqa: E402
from tests.planning.closed_loop import SimulatedScanner, simulate_scan  # noqa: E402
from common import REPO, ensure_dive  # noqa: E402

DATA = REPO / "benchmarks" / "data"
SEEDS = (3, 4, 5, 6, 7)
VIEWS_BUDGET = 10
LENGTH_BUDGET = 300.0  # m
WEIGHTS = {"nbv": {}, "frontier": {"w_d": 0.4, "w_f": 0.6, "w_ct": 0.0},
           "nbv_region": {"band": 0.0, "w_d": 0.1, "w_f": 0.8, "w_ct": 0.1}}
ORBIT_VIEWS = 8


def orbit(scene, vm, regions, cfg) -> list[tuple[int, float, float]]:
    """The orbit baseline's (views, path m, coverage) after each view."""
    nbv, here = scan_setup(vm, regions, cfg)  # the NBV loop's grid, refreshed by each scan, and its start
    scanner = SimulatedScanner(scene, vm, nbv, cfg)
    samples = object_surface_samples(scene)
    safety = cfg.scan.safety_distance
    history = [(0, 0.0, scanner.coverage(samples))]
    length = 0.0
    for r in regions:
        lo, hi = np.array(r["bbox_min"]), np.array(r["bbox_max"])
        centre = (lo + hi) / 2
        radius = np.linalg.norm(hi[:2] - lo[:2]) / 2 + safety
        angles = np.arctan2(*(here[:2] - centre[:2])[::-1]) + np.arange(ORBIT_VIEWS) * 2 * np.pi / ORBIT_VIEWS
        points = centre + radius * np.stack([np.cos(angles), np.sin(angles), np.zeros(ORBIT_VIEWS)], axis=1)
        others = [(np.array(o["bbox_min"]), np.array(o["bbox_max"])) for o in regions if o is not r]
        points = [p for p in points if all(np.linalg.norm(np.maximum(0, np.maximum(a[:2] - p[:2], p[:2] - b[:2])))
                                           >= safety for a, b in others)]
        for p in points:
            d = centre - p
            length += float(np.linalg.norm(p - here))
            scanner(View(p, float(np.arctan2(d[1], d[0])), 0.0, 0.0, 0, 0))
            here = p
            history.append((len(history), length, scanner.coverage(samples)))
    return history


def at_budget(history: list[tuple[int, float, float]], *, views: int | None = None,
              length: float | None = None) -> float:
    """Coverage when the budget ran out, or at the planner's own stop if that came first."""
    within = [h for h in history if (views is None or h[0] <= views) and (length is None or h[1] <= length)]
    return within[-1][2]


def main() -> None:
    results: dict[str, list[tuple[float, float, int, float]]] = {name: [] for name in (*WEIGHTS, "orbit")}
    for seed in SEEDS:
        dive = ensure_dive(DATA / f"breakwater_survey_{seed}", "--scene", "breakwater", "--seed", str(seed),
                           "--no-photo", "--ping-rate", "5")
        ws = DATA / f"breakwater_ws_{seed}"
        subprocess.run([sys.executable, "-m", "auvpost.cli.main", "--quiet", "map", str(dive), "--out", str(ws)],
                       check=True)
        fine, _ = load_map(ws / "map" / "voxels.npz")
        regions = json.loads((ws / "map" / "detections.json").read_text())["detections"]
        scene = build_scene(SimConfig(scene=SceneKind.BREAKWATER, seed=seed))
        for name in results:
            cfg = overlay(PlanConfig(), {"scan": {**WEIGHTS.get(name, {}), "seed": seed}})
            vm = fine.coarsened(cfg.scan.resolution)
            t0 = time.perf_counter()
            if name == "orbit":
                history = orbit(scene, vm, regions, cfg)
            else:
                _, _, records = simulate_scan(scene, vm, regions, cfg)
                history = [(h.views, h.path_length_m, h.coverage) for h in records]
            seconds = time.perf_counter() - t0
            row = (at_budget(history, views=VIEWS_BUDGET), at_budget(history, length=LENGTH_BUDGET),
                   history[-1][0], history[-1][1])
            results[name].append(row)
            print(f"seed {seed} {name:>8}: coverage at start {history[0][2]:.1%}, at {VIEWS_BUDGET} views "
                  f"{row[0]:.1%}, at {LENGTH_BUDGET:.0f} m {row[1]:.1%}; stopped after {row[2]} views, "
                  f"{row[3]:.0f} m, coverage {history[-1][2]:.1%} ({seconds:.1f} s)", flush=True)
    print(f"\n{'planner':>8} | {'at 10 views':>11} | {'at 300 m':>8} | {'views':>5} | {'path m':>6}")
    for name, rows in results.items():
        a = np.array(rows)
        print(f"{name:>8} | {a[:, 0].mean():11.1%} | {a[:, 1].mean():8.1%} | {a[:, 2].mean():5.1f} | "
              f"{a[:, 3].mean():6.0f}")
    print(f"nbv_coverage_at_300m={np.mean([r[1] for r in results['nbv']]):.3f}")


if __name__ == "__main__":
    main()
