"""`auvpost reconstruct` on a bare folder of one camera's photographs (no calibration, no navigation), as a
photogrammetry user hands it one: the SfM time a user waits for, and the dense model's accuracy against the
screened-Poisson surface over the same SfM points (what auvpost delivered for such folders before the one dense
path).

    .venv/bin/python benchmarks/bench_folder.py [--image-size 640x480] [--images 32] [--seed 5] [--camera-rate 2]

The folder holds `--images` consecutive left images of a simulated single-camera dive (`auvpost simulate --scene
manifold --seed S --camera mono --no-survey --image-size WxH`, with `sim.camera.rate` frames per second during the
photo passes, made once under benchmarks/data/), from a quarter of the way into its photo passes, or earlier where
fewer remain after that. `auvpost reconstruct` runs in a fresh process with its defaults (a folder without
a calibration is self-calibrated). Both surfaces are moved onto the truth by the similarity of the model's camera
centres to the true ones, then ICP, and scored against the true surfaces the cameras could see (F-score at 1, 2
and 5 cm, inside the manifold's box + 0.5 m). Last line: folder_sfm_seconds=X (the goal for 60 images at 1280 × 720:
≤ 120 s on 2 cores).
"""

from __future__ import annotations

import argparse
import csv
import json
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
import open3d as o3d
import pycolmap

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
sys.path.insert(0, str(Path(__file__).resolve().parent))
from auvpost import meshes  # noqa: E402
from auvpost.io.bag import DiveLog  # noqa: E402
from auvpost.io.nav import camera_poses  # noqa: E402
from auvpost.io.truth import load_trajectory, true_objects_box  # noqa: E402
from auvpost.photogrammetry import metrics  # noqa: E402
from auvpost.photogrammetry.sfm import similarity  # noqa: E402
from auvpost.surface.config import ModelConfig  # noqa: E402
from auvpost.surface.mesh import surface  # noqa: E402
from common import REPO, ensure_dive  # noqa: E402

MAX_DEPTH = 5.0  # m: the truth the cameras could see, as reconstruct's max_depth


def write_folder(dive: Path, folder: Path, count: int) -> dict[str, float]:
    """The dive's left images from a quarter into the photo passes, as PNGs; {name reconstruct gives: time}."""
    folder.mkdir(parents=True)
    with DiveLog(dive) as log:
        times = np.array([f.t for f in log.stereo()])
        start = float(times[max(0, min(len(times) // 4, len(times) - count))])
        written = {}
        for i, frame in enumerate(log.stereo(start=start)):
            if i == count:
                break
            cv2.imwrite(str(folder / f"img_{i:03d}.png"), frame.left)
            written[f"img_{i:03d}.jpg"] = frame.t
    return written


def score(mesh: o3d.geometry.TriangleMesh, align: np.ndarray, scene, truth_pts: np.ndarray, box) -> dict[str, float]:
    mesh = o3d.geometry.TriangleMesh(mesh)
    mesh.transform(align)
    mesh.transform(meshes.refine_registration(meshes.sample(mesh, 200_000), truth_pts))
    return meshes.evaluate(mesh.crop(o3d.geometry.AxisAlignedBoundingBox(*box)), scene, truth_pts)["fscore"]


def sparse_poisson(sparse: Path) -> o3d.geometry.TriangleMesh:
    """Screened Poisson over the SfM points (`auvpost model`'s surface step: normals turned towards the cameras that
    saw each point), trimmed to within three point spacings of them: the surface of the sparse points alone."""
    rec = pycolmap.Reconstruction(sparse)
    centres = {i: im.cam_from_world().inverse().translation for i, im in rec.images.items() if im.has_pose}
    tracks = list(rec.points3D.values())
    points = np.array([p.xyz for p in tracks])
    towards = np.array([np.mean([centres[e.image_id] for e in p.track.elements], axis=0) for p in tracks]) - points
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    spacing = float(np.median(pcd.compute_nearest_neighbor_distance()))
    pcd.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=4.0 * spacing, max_nn=30))
    normals = np.asarray(pcd.normals)
    normals[np.sum(normals * towards, axis=1) < 0] *= -1.0
    pcd.normals = o3d.utility.Vector3dVector(normals)
    return surface(pcd, spacing, ModelConfig(), None)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--image-size", default="640x480")
    ap.add_argument("--images", type=int, default=32)
    ap.add_argument("--seed", type=int, default=5)
    ap.add_argument("--camera-rate", type=float, default=2.0, help="frames per second (the simulator's default: 2)")
    args = ap.parse_args()
    name = f"folder_mono_{args.image_size}_{args.seed}" + (f"_{args.camera_rate:g}hz" if args.camera_rate != 2.0 else "")
    work = Path(tempfile.mkdtemp(prefix="bench_folder_"))
    sim_config = work / "sim.yaml"
    sim_config.write_text(f"sim:\n  camera:\n    rate: {args.camera_rate}\n")
    dive = ensure_dive(REPO / "benchmarks" / "data" / name, "--scene", "manifold", "--seed", str(args.seed),
                       "--camera", "mono", "--no-survey", "--image-size", args.image_size, "--config", str(sim_config))
    try:
        times = write_folder(dive, work / "images", args.images)
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "auvpost.cli.main", "--quiet", "reconstruct", str(work / "images"),
                        "--out", str(work / "ws")], check=True)
        wall = time.perf_counter() - t0
        out = work / "ws" / "reconstruct"
        m = json.loads((out / "metrics.json").read_text())
        with (out / "cameras.csv").open() as fh:
            rows = list(csv.DictReader(fh))
        with DiveLog(dive) as log:
            cal, _, body_from_left, _ = log.stereo_rig()
        truth = dive / "truth"
        cams = camera_poses(load_trajectory(truth / "trajectory.csv"), body_from_left,
                            np.array([times[r["name"]] for r in rows]), cal)
        model_c = np.array([[float(r["x"]), float(r["y"]), float(r["z"])] for r in rows])
        s, r, t = similarity(model_c, cams.centres)
        align = np.eye(4)
        align[:3, :3], align[:3, 3] = s * r, t
        scene = o3d.io.read_triangle_mesh(str(truth / "scene.ply"))
        box = true_objects_box(truth, 0.5)
        truth_pts = metrics.visible_samples(scene, [cams.world_from_camera(i) for i in range(len(rows))], cal,
                                            MAX_DEPTH, box)
        (camera,) = pycolmap.Reconstruction(out / "sparse").cameras.values()
        sfm = m["seconds_sfm"]
        print(f"{len(times)} images {args.image_size} (at {args.camera_rate:g} Hz), no calibration, no navigation; "
              f"seed {args.seed}; 2 cores")
        print(f"registered {m['images_registered']}/{m['images_selected']} (of {m['images_total']}); focal length "
              f"{camera.params[0]:.1f} px self-calibrated, true {cal.K[0, 0]:.1f} px")
        print(f"reconstruct {wall:.1f} s in a fresh process: SfM {sum(sfm.values()):.1f} s (extract {sfm['extract']:.1f}, "
              f"match {sfm['match']:.1f}, map {sfm['map']:.1f}), dense {m['seconds_dense']:.1f} s")
        dense = score(o3d.io.read_triangle_mesh(str(out / "model.ply")), align, scene, truth_pts, box)
        poisson = score(sparse_poisson(out / "sparse"), align, scene, truth_pts, box)
        print(f"{'':22} {'F@1cm':>6} {'F@2cm':>6} {'F@5cm':>6}")
        for name, f in (("dense (auvpost)", dense), ("Poisson of SfM points", poisson)):
            print(f"{name:22} {f['0.01']:6.3f} {f['0.02']:6.3f} {f['0.05']:6.3f}")
        print(f"folder_sfm_seconds={sum(sfm.values()):.1f}")
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
