"""CP identification time per frame: maximum clique (auvpost's default) against the paper's exhaustive search.

    .venv/bin/python benchmarks/bench_reference.py

Random models of N CPs, σ = 1 cm, a quarter of the CPs hidden, the rest of the M cloud points outliers; five
frames per cell; the exhaustive search stops after the default check budget per frame (a capped frame counts as not
identified).
Prints the table (median ms per frame and correct-assignment rate for both) and the last line
clique_ms_N20_M200=X (goal ≤ 100 ms, and every cell with M ≤ 60 under 50 ms).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from auvpost.referencing.config import ReferenceConfig  # noqa: E402
from auvpost.referencing.identify import identify_clique, identify_exhaustive  # noqa: E402
from tests.referencing.test_identify import scene  # noqa: E402

FRAMES = 5
MAX_CHECKS = ReferenceConfig().exhaustive_max_checks


def main() -> None:
    identify_clique(*scene(0, 5, 6)[:2])  # compile outside the timing
    print(f"{'N':>3} {'M':>4} | {'clique ms':>9} {'correct':>7} | {'exhaustive ms':>13} {'correct':>7} {'capped':>6}")
    result = None
    for n in (10, 20, 40):
        for m in (12, 24, 60, 200):
            c_ms, c_ok, e_ms, e_ok, capped = [], 0, [], 0, 0
            for f in range(FRAMES):
                model, cloud, truth = scene(1000 * n + 10 * m + f, n, m)
                t0 = time.perf_counter()
                got = identify_clique(model, cloud, sigma=0.01)
                c_ms.append(1000 * (time.perf_counter() - t0))
                c_ok += got.best == truth and not got.ambiguous
                ex = identify_exhaustive(model, cloud, sigma=0.01, max_checks=MAX_CHECKS)
                e_ms.append(1000 * ex.seconds)
                capped += not ex.finished
                e_ok += ex.finished and ex.best is not None and set(ex.best.items()) <= set(truth.items())
            print(f"{n:>3} {m:>4} | {np.median(c_ms):9.1f} {c_ok / FRAMES:7.0%} | "
                  f"{np.median(e_ms):13.1f} {e_ok / FRAMES:7.0%} {capped:>6}")
            if (n, m) == (20, 200):
                result = float(np.median(c_ms))
    print(f"clique_ms_N20_M200={result:.1f}")


if __name__ == "__main__":
    main()
