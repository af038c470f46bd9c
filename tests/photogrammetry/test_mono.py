"""`auvpost reconstruct` with one camera: a simulated mono dive the defaults were not tuned on (the manifold, seed 5:
another layout and track), metric from the navigation priors; and a bare folder of its images (no calibration, no
navigation), self-calibrated, scored after a similarity alignment to the truth."""

from __future__ import annotations

import csv
import json

import cv2
import numpy as np
import open3d as o3d
import pycolmap
import pytest

from auvpost import meshes
from auvpost.io.bag import DiveLog
from auvpost.io.nav import camera_poses
from auvpost.io.truth import load_trajectory, true_objects_box
from auvpost.photogrammetry import metrics
from auvpost.photogrammetry.sfm import similarity
from auvpost.sim.dive import simulate
from tests.conftest import sim_config
from tests.helpers import run_cli
from tests.photogrammetry.test_reconstruct import fast_config

WINDOW = 16.0  # s of the photo passes: 32 images


@pytest.fixture(scope="module")
def mono_dive(tmp_path_factory):
    """The photo passes alone, one camera."""
    cfg = sim_config(scene="manifold", seed=5, survey=False, camera={"rig": "mono"})
    return simulate(cfg, tmp_path_factory.mktemp("mono") / "dive")


@pytest.fixture(scope="module")
def window(mono_dive):
    with DiveLog(mono_dive) as log:
        assert not log.is_stereo
        times = np.array([f.t for f in log.stereo()])
    start = float(times[len(times) // 4])
    return start, start + WINDOW


def test_a_mono_dive_is_metric_from_the_navigation(mono_dive, window, tmp_path):
    cfg = fast_config(tmp_path)
    result = run_cli("reconstruct", mono_dive, "--out", tmp_path / "ws", "--start", f"{window[0]:.3f}",
                     "--stop", f"{window[1]:.3f}", "--config", cfg)
    assert result.exit_code == 0, result.stderr
    m = json.loads((tmp_path / "ws" / "reconstruct" / "metrics.json").read_text())
    assert not m["stereo"] and m["metric_scale"] and m["registered_share"] >= 0.95
    assert m["scale_reference"] == "truth" and m["scale_error"] < 0.01, m["scale_error"]
    # the vertical faces, seen at grazing angles by one forward-moving camera, are where the model is incomplete:
    # 0.69 here (the goal is 0.7; the same dive with the stereo rig makes 0.75), and above 0.66 only since a
    # single camera's checked depth needs one frame's map in the TSDF, not two (tsdf_min_estimates)
    assert m["fscore"]["0.02"] >= 0.66 and m["accuracy_median_m"] < 0.01, m["fscore"]


def test_a_folder_of_one_cameras_images_gets_a_dense_model(mono_dive, window, tmp_path):
    """The camera's images alone, no calibration, no navigation: a self-calibrated model of arbitrary scale whose
    focal length is the camera's and whose shape, after a similarity alignment to the truth, is the object's
    (COLMAP's own start, 1.2 × the image width, refines into 713–846 px for the true 457 on this sequence)."""
    folder, times, truth = tmp_path / "images", {}, mono_dive / "truth"
    folder.mkdir()
    with DiveLog(mono_dive) as log:
        cal, _, body_from_left, _ = log.stereo_rig()
        for i, frame in enumerate(log.stereo(start=window[0], stop=window[1])):
            cv2.imwrite(str(folder / f"img_{i:03d}.png"), frame.left)
            times[f"img_{i:03d}.jpg"] = frame.t
    cfg = fast_config(tmp_path)
    result = run_cli("reconstruct", folder, "--out", tmp_path / "ws", "--config", cfg)
    assert result.exit_code == 0, result.stderr
    out = tmp_path / "ws" / "reconstruct"
    m = json.loads((out / "metrics.json").read_text())
    assert not m["stereo"] and not m["metric_scale"] and "arbitrary" in m["scale_reference"]
    assert m["registered_share"] >= 0.9 and (out / "model.glb").exists()
    (camera,) = pycolmap.Reconstruction(out / "sparse").cameras.values()
    assert abs(camera.params[0] / cal.K[0, 0] - 1.0) < 0.02, (camera.params, cal.K[0, 0])
    with (out / "cameras.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    model_c = np.array([[float(r["x"]), float(r["y"]), float(r["z"])] for r in rows])
    cams = camera_poses(load_trajectory(truth / "trajectory.csv"), body_from_left,
                        np.array([times[r["name"]] for r in rows]), cal)
    s, r, t = similarity(model_c, cams.centres)
    align = np.eye(4)
    align[:3, :3], align[:3, 3] = s * r, t
    model = o3d.io.read_triangle_mesh(str(out / "model.ply"))
    model.transform(align)
    scene = o3d.io.read_triangle_mesh(str(truth / "scene.ply"))
    box = true_objects_box(truth, 0.5)
    truth_pts = metrics.visible_samples(scene, [cams.world_from_camera(i) for i in range(len(rows))], cal, 5.0, box)
    model.transform(meshes.refine_registration(meshes.sample(model, 200_000), truth_pts))
    score = meshes.evaluate(model.crop(o3d.geometry.AxisAlignedBoundingBox(*box)), scene, truth_pts)
    assert score["fscore"]["0.05"] >= 0.6, score["fscore"]
