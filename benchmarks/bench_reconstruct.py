"""SfM: auvpost against pycolmap as a COLMAP user runs it on a calibrated stereo sequence, on the same images.

    .venv/bin/python benchmarks/bench_reconstruct.py [--start 142 --stop 184] [--runs 3] [--config fast.yaml]

The fair peer (what COLMAP's documentation recommends for video-like sequences from a calibrated rig): SIFT at
COLMAP's defaults, the calibrated intrinsics fixed (the CameraInfo as its COLMAP model), the stereo pair as a rig
(`rig_configurator`: the calibrated right ← left transform, not refined), sequential matching with the same overlap
as auvpost's incremental fallback, incremental mapping. auvpost runs `reconstruct`'s SfM with the defaults (or
--config's): the same SIFT and rig, then its navigation mapper (each frame's pair matched and triangulated at the
navigation pose, the frames whose views overlap matched, every track triangulated, bundle adjusted; docs/reconstruct.md). The images are the sample dive's stereo pairs, grey-world +
CLAHE corrected (as auvpost uses them), written once. Runs interleave (auvpost, peer, auvpost, ...); medians.
Prints both sides' stage times, registration and left-camera RMSE against the truth (after a similarity alignment
for both), then the last line sfm_time_ratio_vs_fair_pycolmap=X (goal ≤ 0.5 at equal or better registration).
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
from auvpost.config import Config, load_config, overlay  # noqa: E402
from auvpost.io.bag import DiveLog  # noqa: E402
from auvpost.io.nav import camera_poses  # noqa: E402
from auvpost.io.truth import load_trajectory  # noqa: E402
from auvpost.photogrammetry.images import ImageSet, from_dive  # noqa: E402
from auvpost.photogrammetry.sfm import apply_rig, centres, colmap_camera, colmap_log, run_sfm, similarity  # noqa: E402
from common import SAMPLE  # noqa: E402


def camera_rmse(at: dict[str, np.ndarray], truth: dict[str, np.ndarray]) -> float:
    names = sorted(set(at) & set(truth))
    src, dst = np.array([at[n] for n in names]), np.array([truth[n] for n in names])
    s, r, t = similarity(src, dst)
    return float(np.sqrt(np.mean(np.sum((src @ (s * r).T + t - dst) ** 2, axis=1))))


def fair_pycolmap(images: ImageSet, work: Path, overlap: int) -> tuple[dict[str, float], int, dict[str, np.ndarray]]:
    db = work / "peer.db"
    db.unlink(missing_ok=True)
    names = [f"{side}/{n}" for side in ("left", "right") for n in images.names]
    reader = pycolmap.ImageReaderOptions()
    camera = colmap_camera(images.left)
    reader.camera_model = str(camera.model).rsplit(".", 1)[-1]
    reader.camera_params = ",".join(str(v) for v in camera.params)
    extraction = pycolmap.FeatureExtractionOptions()
    extraction.num_threads = -1
    seconds = {}
    t0 = time.perf_counter()
    pycolmap.extract_features(db, images.root, image_names=names, camera_mode=pycolmap.CameraMode.PER_FOLDER,
                              reader_options=reader, extraction_options=extraction)
    seconds["extract"] = time.perf_counter() - t0
    with pycolmap.Database.open(db) as database:
        apply_rig(images, database)
    t0 = time.perf_counter()
    pairing = pycolmap.SequentialPairingOptions()
    pairing.overlap = overlap
    pycolmap.match_sequential(db, pairing_options=pairing)
    seconds["match"] = time.perf_counter() - t0
    opts = pycolmap.IncrementalPipelineOptions()
    opts.num_threads = -1
    opts.ba_refine_focal_length = opts.ba_refine_principal_point = opts.ba_refine_extra_params = False
    opts.ba_refine_sensor_from_rig = False
    out = work / "peer"
    shutil.rmtree(out, ignore_errors=True)
    out.mkdir()
    t0 = time.perf_counter()
    models = pycolmap.incremental_mapping(db, images.root, out, opts)
    seconds["map"] = time.perf_counter() - t0
    rec = max(models.values(), key=lambda r: r.num_reg_images()) if models else None
    at = {n: c for n, c in centres(rec).items() if n.startswith("left/")} if rec else {}
    return seconds, (rec.num_reg_images() if rec else 0), at


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--start", type=float, default=None)
    ap.add_argument("--stop", type=float, default=None)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--config", type=Path, default=None, help="an auvpost.yaml overlay for auvpost's side")
    args = ap.parse_args()
    base = load_config(config_file=args.config) if args.config else Config()
    cfg = overlay(base, {"reconstruct": {"start": args.start, "stop": args.stop}}).reconstruct
    work = Path(tempfile.mkdtemp(prefix="bench_reconstruct_"))
    try:
        with DiveLog(SAMPLE / "dive.mcap") as log:
            images = from_dive(log, work / "images", cfg, region=None)
        truth_left = camera_poses(load_trajectory(SAMPLE / "truth" / "trajectory.csv"), images.body_from_left,
                                  images.times, images.left).centres
        truth = {f"left/{n}": c for n, c in zip(images.names, truth_left)}
        ours, theirs = [], []
        for run in range(args.runs):
            (work / "ours").mkdir(exist_ok=True)
            t0 = time.perf_counter()
            sparse = run_sfm(images, work / "ours", cfg)
            total = time.perf_counter() - t0
            at = {f"left/{n}": p[:3, 3] for n, p in sparse.world_from_left.items()}
            ours.append((total, sparse.seconds, sparse.registered, camera_rmse(at, truth)))
            with colmap_log(work / "peer.log"):
                t0 = time.perf_counter()
                stages, registered, at = fair_pycolmap(images, work, cfg.sequential_overlap)
                total = time.perf_counter() - t0
            theirs.append((total, stages, registered, camera_rmse(at, truth) if len(at) >= 3 else float("nan")))
            print(f"run {run + 1}: auvpost {ours[-1][0]:.1f} s, pycolmap {theirs[-1][0]:.1f} s", flush=True)
        n = len(images.names) * 2
        print(f"images: {n} ({len(images.names)} stereo pairs, {images.left.width} × {images.left.height}); "
              f"{args.runs} interleaved runs, medians")
        print(f"{'':16} {'SfM s':>7} {'extract':>8} {'match':>7} {'map':>7} {'registered':>11} {'left RMSE m':>12}")
        for name, runs in (("auvpost", ours), ("fair pycolmap", theirs)):
            med = lambda k: float(np.median([r[1][k] for r in runs]))  # noqa: E731
            print(f"{name:16} {np.median([r[0] for r in runs]):7.1f} {med('extract'):8.1f} {med('match'):7.1f} "
                  f"{med('map'):7.1f} {int(np.median([r[2] for r in runs])):>5}/{n:<5} {np.median([r[3] for r in runs]):12.4f}")
        ratio = np.median([r[0] for r in ours]) / np.median([r[0] for r in theirs])
        print(f"sfm_time_ratio_vs_fair_pycolmap={ratio:.3f}")
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
