"""`auvpost reconstruct` on part of the sample dive's photo passes, delivered in the referenced object's frame
(a bare folder of images: tests/photogrammetry/test_mono.py)."""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

import numpy as np
import open3d as o3d
import pytest
import trimesh
import yaml

from tests.conftest import SAMPLE
from tests.helpers import assert_clean_error, run_cli

# the tests' windows at a fraction of the defaults' cost: fewer SIFT features, found at the images' own size (no 2×
# upsampling first), SGBM's 3-way aggregation (not all 8 paths), a smaller mesh and texture; the dense defaults run
# in tests/report (the inspection pipeline), all the defaults in `make demo`
FAST = {"reconstruct": {"sift_max_features": 2048, "sift_first_octave": 0, "sgbm_mode": "three_way",
                        "spatial_neighbors": 10, "target_triangles": 40000, "texture_size": 1024}}


def fast_config(folder: Path) -> Path:
    """FAST written as a --config file in folder."""
    path = folder / "fast.yaml"
    path.write_text(yaml.safe_dump(FAST))
    return path


@pytest.fixture(scope="module")
def model(tmp_path_factory):
    """13 s of the photo passes: 26 stereo pairs over the manifold, after `reference`, delivered in the referenced
    object's frame."""
    root = tmp_path_factory.mktemp("reconstruct")
    assert run_cli("reference", SAMPLE, "--out", root).exit_code == 0
    cfg = root / "object.yaml"
    cfg.write_text(yaml.safe_dump({"reconstruct": {**FAST["reconstruct"], "frame": "object"}}))
    result = run_cli("reconstruct", SAMPLE, "--out", root, "--start", "150", "--stop", "163", "--config", cfg)
    assert result.exit_code == 0, result.stderr
    return root / "reconstruct"


def test_registration_scale_and_accuracy_against_the_truth(model):
    m = json.loads((model / "metrics.json").read_text())
    assert m["images_total"] == 52 and m["dropped"]["blurred"] == 0 and m["stereo"] and m["metric_scale"]
    assert m["registered_share"] >= 0.95
    assert m["scale_reference"] == "truth" and m["scale_error"] < 0.005
    assert m["camera_position_rmse_m"] < 0.05  # the refined cameras against the true ones
    # placed through the referenced frames' CP fits, the model sits on the object within centimetres (through the
    # navigation and the object database it would be 0.1–0.5 m off)
    assert m["frame"] == "object manifold_1" and m["placement_frames"] >= 3
    assert m["placement_error_m"] <= 0.05 and m["placement_error_deg"] < 1.0, (m["placement_error_m"], m["placement_error_deg"])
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
    # the navigation's centres, moved into the object's frame by the same placement, stay within its error
    assert len(rows) >= 0.95 * 26 and all(float(r["nav_difference_m"]) < 1.0 for r in rows)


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


def test_the_object_frame_needs_the_referencing(tmp_path):
    cfg = tmp_path / "object.yaml"
    cfg.write_text(yaml.safe_dump({"reconstruct": {"frame": "object"}}))
    assert_clean_error(run_cli("reconstruct", SAMPLE, "--out", tmp_path, "--config", cfg), "auvpost reference")
