"""Next-best-view scanning in simulation on the breakwater scene (three 12 × 12 × 8 m blocks, safety distance 6 m,
as in the paper's simulation): surface coverage against views and path length, for frontier weights (w_f ≫ w_ct)
and contour-following weights (w_ct ≫ w_f), each view really scanned against the true scene.

    .venv/bin/python benchmarks/bench_nbv.py

The start map is the one `auvpost map` builds from a simulated MBES survey of the scene (seed 3, from above at
15 m altitude, so the blocks' sides are mostly unseen). The last line is frontier_coverage_at_end=X (goal ≥ 0.9).
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from auvpost.config import overlay  # noqa: E402
from auvpost.mapping.store import load_map  # noqa: E402
from auvpost.planning.config import PlanConfig  # noqa: E402
from auvpost.sim.config import SceneKind, SimConfig  # noqa: E402
from tests.planning.closed_loop import simulate_scan  # noqa: E402
from auvpost.sim.scene import build_scene  # noqa: E402
from common import REPO, ensure_dive  # noqa: E402

DATA = REPO / "benchmarks" / "data"
WEIGHTS = {"frontier": {"w_d": 0.1, "w_f": 0.8, "w_ct": 0.1}, "contour": {"w_d": 0.1, "w_f": 0.1, "w_ct": 0.8}}


def main() -> None:
    dive = ensure_dive(DATA / "breakwater_survey", "--scene", "breakwater", "--seed", "3", "--no-photo", "--ping-rate", "5")
    ws = DATA / "breakwater_ws"
    subprocess.run([sys.executable, "-m", "auvpost.cli.main", "--quiet", "map", str(dive), "--out", str(ws)], check=True)
    fine, _ = load_map(ws / "map" / "voxels.npz")
    regions = json.loads((ws / "map" / "detections.json").read_text())["detections"]
    scene = build_scene(SimConfig(scene=SceneKind.BREAKWATER, seed=3))
    final = {}
    for name, weights in WEIGHTS.items():
        cfg = overlay(PlanConfig(), {"scan": weights})
        vm = fine.coarsened(cfg.scan.resolution)
        t0 = time.perf_counter()
        views, _, history = simulate_scan(scene, vm, regions, cfg)
        seconds = time.perf_counter() - t0
        print(f"\n{name} weights {weights}: {len(views)} views, {seconds:.1f} s")
        print(f"{'views':>5} {'path m':>8} {'coverage':>8} {'frontier voxels':>15}")
        for h in history:
            print(f"{h.views:>5} {h.path_length_m:>8.1f} {h.coverage:>8.1%} {h.frontier:>15}")
        final[name] = history[-1].coverage
    print(f"contour_coverage_at_end={final['contour']:.3f}")
    print(f"frontier_coverage_at_end={final['frontier']:.3f}")


if __name__ == "__main__":
    main()
