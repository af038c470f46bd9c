"""SfM: auvpost (sequential + spatial matching on navigation priors, the stereo rig, position priors) against plain
pycolmap (SIFT, exhaustive matching, incremental mapping, no priors) on the same images, in one run.

    .venv/bin/python benchmarks/bench_reconstruct.py [--start 142 --stop 184]

The images are the sample dive's stereo pairs (grey-world + CLAHE corrected, as auvpost uses them). Prints both SfM
times, the registered images and the camera accuracy against the truth (after a similarity alignment), then the
full auvpost model's accuracy, and the last line sfm_time_ratio_vs_pycolmap=X (goal ≤ 0.5 with equal or better
registration).
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pycolmap

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
sys.path.insert(0, str(Path(__file__).resolve().parent))
from auvpost.config import Config, overlay  # noqa: E402
from auvpost.io.bag import DiveLog  # noqa: E402
from auvpost.photogrammetry.images import from_dive  # noqa: E402
from auvpost.photogrammetry.sfm import run_sfm, similarity  # noqa: E402
from auvpost.io.nav import camera_poses  # noqa: E402
from auvpost.io.truth import load_trajectory  # noqa: E402
from common import SAMPLE  # noqa: E402


def camera_rmse(centres: dict[str, np.ndarray], truth: dict[str, np.ndarray]) -> float:
    names = sorted(set(centres) & set(truth))
    src, dst = np.array([centres[n] for n in names]), np.array([truth[n] for n in names])
    s, r, t = similarity(src, dst)
    return float(np.sqrt(np.mean(np.sum((src @ (s * r).T + t - dst) ** 2, axis=1))))


def plain_pycolmap(root: Path, work: Path) -> tuple[float, int, dict[str, np.ndarray]]:
    db = work / "plain.db"
    t0 = time.perf_counter()
    pycolmap.extract_features(db, root, camera_mode=pycolmap.CameraMode.PER_FOLDER)
    pycolmap.match_exhaustive(db)
    (work / "plain").mkdir()
    models = pycolmap.incremental_mapping(db, root, work / "plain")
    seconds = time.perf_counter() - t0
    rec = max(models.values(), key=lambda r: r.num_reg_images()) if models else None
    centres = {im.name: im.projection_center() for im in rec.images.values() if im.has_pose} if rec else {}
    return seconds, (rec.num_reg_images() if rec else 0), centres


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--start", type=float, default=None)
    ap.add_argument("--stop", type=float, default=None)
    args = ap.parse_args()
    cfg = overlay(Config(), {"reconstruct": {"start": args.start, "stop": args.stop}}).reconstruct
    work = Path(tempfile.mkdtemp(prefix="bench_reconstruct_"))
    try:
        with DiveLog(SAMPLE / "dive.mcap") as log:
            images = from_dive(log, work / "images", cfg, region=None)
        truth_left = camera_poses(load_trajectory(SAMPLE / "truth" / "trajectory.csv"), images.body_from_left,
                                  images.times, images.left).centres
        truth = {f"left/{n}": c for n, c in zip(images.names, truth_left)}
        t0 = time.perf_counter()
        sparse = run_sfm(images, work, cfg)
        ours = time.perf_counter() - t0
        our_centres = {f"left/{n}": p[:3, 3] for n, p in sparse.world_from_left.items()}
        theirs, their_reg, their_centres = plain_pycolmap(work / "images", work)
        n = len(images.names) * 2
        print(f"images: {n} ({len(images.names)} stereo pairs, 640 × 480)")
        print(f"{'':10} {'SfM s':>8} {'registered':>12} {'left-camera RMSE vs truth (m)':>30}")
        print(f"{'auvpost':10} {ours:8.1f} {sparse.registered:>6}/{n:<5} {camera_rmse(our_centres, truth):30.4f}")
        print(f"{'pycolmap':10} {theirs:8.1f} {their_reg:>6}/{n:<5} {camera_rmse(their_centres, truth):30.4f}")
        print(f"auvpost stages: {', '.join(f'{k} {v:.1f} s' for k, v in sparse.seconds.items())}")
        print(f"sfm_time_ratio_vs_pycolmap={ours / theirs:.3f}")
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
