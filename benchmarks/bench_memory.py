"""Memory of `auvpost map` against dive length: a two-hour simulated survey against a ten-minute one over the same
site (the simulator fills a longer duration with more crossing lines over the same area), the same resolution.

    .venv/bin/python benchmarks/bench_memory.py

Each map runs in a fresh process (`auvpost map`); its peak resident memory and its integration speed come from the
step's own summary.json (ru_maxrss of the process; rays / s of the integration). Dives are made once under
benchmarks/data/ (`simulate --scene manifold --seed 21 --duration D --no-photo`). Streaming holds memory to the map
itself: the 2-hour map covers the same area, so its memory may grow only with the voxels the extra lines add.
Last line: map_peak_rss_ratio_2h_vs_10min=X (goal ≤ 1.5).
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import REPO, ensure_dive  # noqa: E402

DURATIONS = {"10min": 600, "2h": 7200}
RESOLUTION = "0.1"


def map_once(dive: Path) -> dict:
    ws = Path(tempfile.mkdtemp(prefix="bench_memory_"))
    try:
        subprocess.run([sys.executable, "-m", "auvpost.cli.main", "--quiet", "map", str(dive), "--out", str(ws),
                        "--resolution", RESOLUTION], check=True)
        return json.loads((ws / "map" / "summary.json").read_text())
    finally:
        shutil.rmtree(ws)


def main() -> None:
    data = REPO / "benchmarks" / "data"
    rows = {}
    for name, seconds in DURATIONS.items():
        dive = ensure_dive(data / f"memory_{name}", "--scene", "manifold", "--seed", "21", "--duration", str(seconds),
                           "--no-photo")
        s = map_once(dive)
        log_mb = sum(p.stat().st_size for p in dive.rglob("*.mcap")) / 2**20
        rows[name] = s
        print(f"{name:>6}: log {log_mb:8.1f} MiB, {s['pings']:6d} pings, {s['rays_integrated']:10d} rays, "
              f"{s['blocks']:6d} blocks, map {s['map_memory_mb']:6.1f} MiB, peak RSS {s['peak_memory_mb']:7.1f} MiB, "
              f"{s['rays_per_second'] / 1e6:5.2f} M rays/s")
    speed = rows["2h"]["rays_per_second"] / rows["10min"]["rays_per_second"]
    print(f"rays_per_second_ratio_2h_vs_10min={speed:.2f}")
    print(f"map_peak_rss_ratio_2h_vs_10min={rows['2h']['peak_memory_mb'] / rows['10min']['peak_memory_mb']:.2f}")


if __name__ == "__main__":
    main()
