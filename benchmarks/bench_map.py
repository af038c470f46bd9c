"""Voxel mapping speed: auvpost's sparse map against OctoMap (pyoctomap) on the same MBES rays, in one run.

    .venv/bin/python benchmarks/bench_map.py [DIVE]

The rays are those of a simulated survey (default: the sample dive, ≥ 100,000 beams), built once through
auvpost's ray builder (eq. 1, per-beam poses) and given to both mappers per ping, from the ping's sensor origin.
OctoMap inserts each ping with insertPointCloud(lazy_eval=True) and one updateInnerOccupancy() at the end, its
fastest use. Each mapper runs five times, each in a fresh process on one core (so peak memory is its own), the
two taking turns, and its fastest run counts. Prints rays/s, peak memory and the agreement (share of voxels known
to both with the same occupied/free state) at 0.1 m and 0.25 m; last line ratio_vs_octomap_0.1m=X (goal ≥ 30).
"""

from __future__ import annotations

import multiprocessing as mp
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import SAMPLE  # noqa: E402


def survey_rays(dive: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(per-ping origins (P, 3), ends (R, 3), ping offsets (P + 1,)) of every valid return of the dive."""
    from auvpost.config import Config
    from auvpost.io.bag import DiveLog
    from auvpost.mapping.rays import RayStats, dive_rays, sonar_poses

    cfg = Config()
    origins, ends, starts = [], [], [0]
    with DiveLog(dive, options=cfg.ingest) as log:
        poses, _ = sonar_poses(log, cfg.map, track=log.nav_track(), body_frame=cfg.ingest.body_frame)
        for _, rays in dive_rays(log, cfg.map, RayStats(), poses):
            for a, b in zip(rays.scan_starts[:-1], rays.scan_starts[1:]):
                if b > a:
                    origins.append(rays.origins[a:b].mean(axis=0))
                    ends.append(rays.ends[a:b][rays.hits[a:b]])
                    starts.append(starts[-1] + len(ends[-1]))
    return np.array(origins), np.concatenate(ends), np.array(starts)


def _status_mb(field: str) -> float:
    with open(f"/proc/{os.getpid()}/status") as fh:
        return next(int(line.split()[1]) for line in fh if line.startswith(field)) / 1024


def _reset_peak() -> float:
    """Reset the process's peak RSS to its current RSS (Linux clear_refs 5) and return the current RSS, MB."""
    with open(f"/proc/{os.getpid()}/clear_refs", "w") as fh:
        fh.write("5")
    return _status_mb("VmRSS")


def _run(engine: str, res: float, origins, ends, starts, queue) -> None:
    """One mapper in a fresh process; peak memory is the growth of the process's peak RSS over the mapping."""
    os.sched_setaffinity(0, {0})  # one core
    n_rays = len(ends)
    if engine == "auvpost":
        from auvpost.mapping.voxels import SensorModel, VoxelMap
        model = SensorModel.from_probabilities(0.7, 0.4, 0.1192, 0.971)
        warm = VoxelMap(res, model, initial_blocks=8)  # compile outside the timing
        warm.integrate(np.repeat(origins[:1], 10, 0), ends[:10], np.ones(10, bool), np.array([0, 10]))
        ray_origins = np.repeat(origins, np.diff(starts), axis=0)  # the same rays, as arrays (input, not map)
        hits = np.ones(n_rays, bool)
        base = _reset_peak()
        t0 = time.perf_counter()
        vm = VoxelMap(res, model)
        vm.integrate(ray_origins, ends, hits, starts)
        seconds = time.perf_counter() - t0
        peak = _status_mb("VmHWM") - base
        ijk, lo = vm.known_voxels()
        result = {"ijk": ijk, "occupied": lo > 0.0}
    else:
        import pyoctomap
        base = _reset_peak()
        tree = pyoctomap.OcTree(res)
        t0 = time.perf_counter()
        for p in range(len(origins)):
            tree.insertPointCloud(ends[starts[p]:starts[p + 1]], origins[p], lazy_eval=True)
        tree.updateInnerOccupancy()
        seconds = time.perf_counter() - t0
        peak = _status_mb("VmHWM") - base
        path = f"/tmp/bench_octomap_{os.getpid()}.bt"
        tree.writeBinary(path)
        result = {"bt": path}
    queue.put({"seconds": seconds, "rays_per_s": n_rays / seconds, "peak_mb": peak, **result})


REPEATS = 5  # each mapper runs this many times, each in a fresh process; the fastest run counts (timeit's rule)


def run_both(res: float, origins, ends, starts) -> tuple[dict, dict]:
    """The fastest of REPEATS runs of each mapper, each run in a fresh process (so peak memory is that run's own),
    the two mappers taking turns, so that a slow spell of the machine falls on both."""
    ctx = mp.get_context("spawn")  # a fresh interpreter: no heap inherited from this one to allocate from
    runs: dict[str, list[dict]] = {"auvpost": [], "octomap": []}
    for _ in range(REPEATS):
        for engine, done in runs.items():
            queue = ctx.Queue()
            proc = ctx.Process(target=_run, args=(engine, res, origins, ends, starts, queue))
            proc.start()
            done.append(queue.get())
            proc.join()
    best = {engine: min(done, key=lambda r: r["seconds"]) for engine, done in runs.items()}
    for r in runs["octomap"]:
        if r is not best["octomap"]:
            os.unlink(r["bt"])
    return best["auvpost"], best["octomap"]


def agreement(ours: dict, octomap_bt: str, res: float, sample: int = 200_000) -> float:
    """Share of voxels known to both maps that both call occupied or both call free."""
    import pyoctomap
    tree = pyoctomap.OcTree(res)
    tree.readBinary(octomap_bt)
    rng = np.random.default_rng(0)
    idx = rng.choice(len(ours["ijk"]), size=min(sample, len(ours["ijk"])), replace=False)
    same = known = 0
    for (i, j, k), occ in zip(ours["ijk"][idx], ours["occupied"][idx]):
        node = tree.search(((i + 0.5) * res, (j + 0.5) * res, (k + 0.5) * res))
        if node is None:
            continue
        known += 1
        same += tree.isNodeOccupied(node) == occ
    return same / max(known, 1)


def main() -> None:
    dive = Path(sys.argv[1]) if len(sys.argv) > 1 else SAMPLE
    origins, ends, starts = survey_rays(dive)
    mean_range = float(np.mean(np.linalg.norm(ends - np.repeat(origins, np.diff(starts), axis=0), axis=1)))
    print(f"dive: {dive}  pings: {len(origins)}  rays: {len(ends)}  mean range: {mean_range:.1f} m")
    ratio = None
    for res in (0.1, 0.25):
        a, o = run_both(res, origins, ends, starts)
        agree = agreement(a, o["bt"], res)
        os.unlink(o["bt"])
        print(f"{res:.2f} m  auvpost {a['rays_per_s']:>11,.0f} rays/s  peak {a['peak_mb']:7.1f} MB | "
              f"OctoMap {o['rays_per_s']:>9,.0f} rays/s  peak {o['peak_mb']:7.1f} MB | "
              f"speed-up {a['rays_per_s'] / o['rays_per_s']:5.1f}x  agreement {100 * agree:.2f} %")
        if res == 0.1:
            ratio = a["rays_per_s"] / o["rays_per_s"]
    print(f"ratio_vs_octomap_0.1m={ratio:.2f}")


if __name__ == "__main__":
    main()
