"""`auvpost reconstruct` on part of the sample dive's photo passes, and on a bare folder of images."""

from __future__ import annotations

import csv
import json
import shutil

import cv2
import numpy as np
import open3d as o3d
import pytest
import trimesh
import yaml

from auvpost.io.bag import DiveLog
from tests.conftest import SAMPLE
from tests.helpers import assert_clean_error, run_cli

FAST = {"reconstruct": {"sift_max_features": 2048, "spatial_neighbors": 10, "target_triangles": 40000, "texture_size": 1024}}


@pytest.fixture(scope="module")
def model(tmp_path_factory):
    """13 s of the photo passes: 26 stereo pairs over the manifold."""
    root = tmp_path_factory.mktemp("reconstruct")
    cfg = root / "fast.yaml"
    cfg.write_text(yaml.safe_dump(FAST))
    result = run_cli("reconstruct", SAMPLE, "--out", root, "--start", "150", "--stop", "163", "--config", cfg)
    assert result.exit_code == 0, result.stderr
    return root / "reconstruct"


def test_registration_scale_and_accuracy_against_the_truth(model):
    m = json.loads((model / "metrics.json").read_text())
    assert m["images_total"] == 52 and m["dropped"]["blurred"] == 0 and m["stereo"] and m["metric_scale"]
    assert m["registered_share"] >= 0.95
    assert m["scale_reference"] == "truth" and m["scale_error"] < 0.005
    assert m["camera_position_rmse_m"] < 0.05  # the refined cameras against the true ones
    # the delivered model sits where the navigation put it: decimetres off the truth, not centimetres nor metres
    assert 0.0 < m["placement_error_m"] < 1.0 and m["placement_error_deg"] < 5.0
    # 13 s of passes see much of the object from one side only: the model is accurate (median 1.2 cm, 97 % of it
    # within 5 cm of the truth), its completeness is what these images allow (the whole dive: docs/reconstruct.md)
    assert m["accuracy_median_m"] < 0.03 and m["precision"]["0.05"] > 0.9
    assert m["completeness_median_m"] < 0.15
    assert set(m["fscore"]) == {"0.01", "0.02", "0.05"} and m["fscore"]["0.05"] > m["fscore"]["0.02"] > m["fscore"]["0.01"] > 0


def test_outputs_reload_with_their_texture(model):
    scene = trimesh.load(model / "model.glb")
    mesh = next(iter(scene.geometry.values()))
    assert len(mesh.faces) > 1000
    image = mesh.visual.material.baseColorTexture
    assert image is not None and image.size == (1024, 1024)
    assert np.asarray(image).std() > 10  # a real picture, not a flat colour
    obj = trimesh.load(model / "model.obj")
    assert obj.visual.kind == "texture" and (model / "model.mtl").exists() and (model / "model_texture.png").exists()
    ply = o3d.io.read_triangle_mesh(str(model / "model.ply"))
    assert ply.has_vertex_colors() and len(ply.triangles) == len(mesh.faces)
    sparse = (model / "sparse")
    assert {"cameras.bin", "images.bin", "points3D.bin"} <= {p.name for p in sparse.iterdir()}
    with (model / "cameras.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) >= 0.95 * 26 and all(float(r["nav_difference_m"]) < 1.0 for r in rows)


def test_a_folder_of_images_without_navigation(tmp_path):
    """Mono images, no calibration, no poses: still a model, at an arbitrary scale, said so."""
    folder = tmp_path / "images"
    folder.mkdir()
    with DiveLog(SAMPLE / "dive.mcap") as log:
        for i, frame in enumerate(log.stereo(start=150, stop=162)):
            cv2.imwrite(str(folder / f"img_{i:03d}.png"), frame.left)
    result = run_cli("reconstruct", folder, "--out", tmp_path / "ws")
    assert result.exit_code == 0, result.stderr
    m = json.loads((tmp_path / "ws" / "reconstruct" / "metrics.json").read_text())
    assert not m["stereo"] and not m["metric_scale"] and "arbitrary" in m["scale_reference"]
    assert m["registered_share"] >= 0.9 and m["triangles"] > 100
    assert (tmp_path / "ws" / "reconstruct" / "model.glb").exists()


def test_bad_inputs_are_one_line(tmp_path):
    folder = tmp_path / "few"
    folder.mkdir()
    shutil.copy(SAMPLE / "objects.yaml", folder / "notes.yaml")
    assert_clean_error(run_cli("reconstruct", folder, "--out", tmp_path / "ws"), "usable images")
    bad = tmp_path / "cal"
    (bad / "left").mkdir(parents=True)
    (bad / "right").mkdir()
    for i in range(3):
        for side in ("left", "right"):
            o3d.io.write_image(str(bad / side / f"{i}.png"), o3d.geometry.Image(np.zeros((8, 8, 3), np.uint8)))
    (bad / "calibration.yaml").write_text("width: 8\n")
    assert_clean_error(run_cli("reconstruct", bad, "--out", tmp_path / "ws2"), "invalid calibration")
