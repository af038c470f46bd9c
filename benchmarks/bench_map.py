"""Voxel mapping speed: auvpost's sparse map against OctoMap (pyoctomap) on the same MBES rays, in one run.

    .venv/bin/python benchmarks/bench_map.py [DIVE]

The rays are those of a simulated survey (default: a 10-minute one, `simulate --duration 600 --no-photo --seed 11`),
built once through auvpost's ray builder (eq. 1, per-beam poses) and given to both mappers per ping, from the
ping's sensor origin. OctoMap inserts each ping with insertPointCloud(lazy_eval=True) and one
updateInnerOccupancy() at the end, its fastest use. Kernel figure: each mapper runs five times, each in a fresh
process on one core (so peak memory is its own), the two taking turns, and its fastest run counts; rays/s over the
insertion alone. Agreement: over the union of the voxels either map knows (known to one only: a disagreement), and
the occupied voxels' IoU. End to end: `auvpost map` in a fresh process (imports, numba kernels loaded from the
cache, reading the log, the map and every product of the step) against a fresh process that reads the same log
with auvpost's reader, inserts it into OctoMap and writes the .bt; medians of three runs, taking turns.
Last lines: ratio_vs_octomap_0.1m=X (goal ≥ 30) and ratio_vs_octomap_0.1m_end_to_end=Y (goal ≥ 10).
"""

from __future__ import annotations

import multiprocessing as mp
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(1, str(Path(__file__).resolve().parent.parent))
from common import REPO, ensure_dive  # noqa: E402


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


def _keys(ijk: np.ndarray) -> np.ndarray:
    """One int64 per voxel index (21 bits per axis, offset so that negative indices fit)."""
    v = ijk.astype(np.int64) + (1 << 20)
    return (v[:, 0] << 42) | (v[:, 1] << 21) | v[:, 2]


def octomap_voxels(octomap_bt: str, res: float) -> tuple[np.ndarray, np.ndarray]:
    """(voxel keys, occupied) of every voxel an OctoMap tree knows, its pruned leaves expanded to the resolution."""
    import pyoctomap
    tree = pyoctomap.OcTree(res)
    tree.readBinary(octomap_bt)
    blocks: dict[int, list] = {}
    for leaf in tree.begin_leafs():
        size = leaf.getSize()
        corner = np.asarray(leaf.getCoordinate()) - size / 2
        blocks.setdefault(int(round(size / res)), []).append((*corner, tree.isNodeOccupied(leaf.current_node)))
    keys, occupied = [], []
    for cells, leaves in blocks.items():
        arr = np.array(leaves, float)
        first = np.round(arr[:, :3] / res).astype(np.int64)
        offsets = np.stack(np.meshgrid(*[np.arange(cells)] * 3, indexing="ij"), -1).reshape(-1, 3)
        ijk = (first[:, None, :] + offsets[None]).reshape(-1, 3)
        keys.append(_keys(ijk))
        occupied.append(np.repeat(arr[:, 3] > 0, len(offsets)))
    return np.concatenate(keys), np.concatenate(occupied)


def agreement(ours: dict, octomap_bt: str, res: float) -> dict[str, float]:
    """Over the union of the voxels either map knows (a voxel known to one map only counts as a disagreement): the
    share both call occupied or both call free; beside it the same share over the voxels known to both, and the
    IoU of the occupied voxels."""
    o_keys, o_occ = octomap_voxels(octomap_bt, res)
    a_keys = _keys(ours["ijk"])
    a_occ = ours["occupied"]
    both, ia, io = np.intersect1d(a_keys, o_keys, assume_unique=True, return_indices=True)
    same = int(np.sum(a_occ[ia] == o_occ[io]))
    union = len(a_keys) + len(o_keys) - len(both)
    occ_both = int(np.sum(a_occ[ia] & o_occ[io]))
    occ_union = int(a_occ.sum() + o_occ.sum()) - occ_both
    return {"union": same / union, "known_to_both": same / max(len(both), 1), "occupied_iou": occ_both / occ_union,
            "only_auvpost": (len(a_keys) - len(both)) / union, "only_octomap": (len(o_keys) - len(both)) / union,
            "known": (len(a_keys), len(o_keys), len(both))}


def octomap_end_to_end(dive: Path, res: float, out: Path) -> None:
    """The OctoMap user's whole job in this process: read the log's rays, insert them, write the .bt."""
    import pyoctomap
    origins, ends, starts = survey_rays(dive)
    tree = pyoctomap.OcTree(res)
    for p in range(len(origins)):
        tree.insertPointCloud(ends[starts[p]:starts[p + 1]], origins[p], lazy_eval=True)
    tree.updateInnerOccupancy()
    tree.writeBinary(str(out))


def end_to_end(dive: Path, res: float, scratch: Path) -> tuple[float, float]:
    """Median wall seconds of END_TO_END fresh processes per mapper, taking turns: `auvpost map` (reading, rays, map,
    elevation and information maps, detections, exports; numba kernels loaded from the cache) and the same log
    read by auvpost's reader into OctoMap, written as .bt."""
    auvpost_cmd = [sys.executable, "-m", "auvpost.cli.main", "--quiet", "map", str(dive), "--out", str(scratch / "ws"),
                   "--resolution", str(res), "--force"]
    octomap_cmd = [sys.executable, __file__, "--octomap", str(dive), str(res), str(scratch / "octomap.bt")]
    # Python's bytecode cache on for both, as in any installed package (a sandbox may set PYTHONDONTWRITEBYTECODE,
    # and every fresh process would then compile the sources it imports)
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    for cmd in (auvpost_cmd, octomap_cmd):  # fill the numba and bytecode caches of a new checkout; not timed
        subprocess.run(cmd, check=True, env=env)
    times: dict[str, list[float]] = {"auvpost": [], "octomap": []}
    for _ in range(END_TO_END):
        for name, cmd in (("auvpost", auvpost_cmd), ("octomap", octomap_cmd)):
            t0 = time.perf_counter()
            subprocess.run(cmd, check=True, env=env)
            times[name].append(time.perf_counter() - t0)
    return float(np.median(times["auvpost"])), float(np.median(times["octomap"]))


END_TO_END = 3


def main() -> None:
    if sys.argv[1:2] == ["--octomap"]:
        octomap_end_to_end(Path(sys.argv[2]), float(sys.argv[3]), Path(sys.argv[4]))
        return
    dive = Path(sys.argv[1]) if len(sys.argv) > 1 else ensure_dive(
        REPO / "benchmarks" / "data" / "survey600", "--duration", "600", "--no-photo", "--seed", "11")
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
              f"speed-up {a['rays_per_s'] / o['rays_per_s']:5.1f}x")
        print(f"          known voxels: auvpost {agree['known'][0]:,}, OctoMap {agree['known'][1]:,}, both "
              f"{agree['known'][2]:,}; agreement over their union {100 * agree['union']:.2f} % "
              f"(known to auvpost only {100 * agree['only_auvpost']:.2f} %, to OctoMap only "
              f"{100 * agree['only_octomap']:.2f} %), over the voxels known to both {100 * agree['known_to_both']:.2f} %, "
              f"occupied IoU {agree['occupied_iou']:.3f}")
        if res == 0.1:
            ratio = a["rays_per_s"] / o["rays_per_s"]
    with tempfile.TemporaryDirectory() as scratch:
        ours, theirs = end_to_end(dive, 0.1, Path(scratch))
    print(f"end to end at 0.10 m, fresh processes (median of {END_TO_END}): auvpost map {ours:.1f} s, "
          f"OctoMap {theirs:.1f} s")
    print(f"ratio_vs_octomap_0.1m={ratio:.2f}")
    print(f"ratio_vs_octomap_0.1m_end_to_end={theirs / ours:.2f}")


if __name__ == "__main__":
    main()
