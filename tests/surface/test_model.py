"""`auvpost model`: meshes from range returns, scored against the simulator's truth and a real file's soundings."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh
import yaml
from scipy.spatial import cKDTree

from auvpost.io.hydro.survey import SurveyLog
from tests.helpers import REALDATA, assert_clean_error, run_cli, write_survey_log


def test_the_manifold_from_the_mbes_alone(mapped):
    dive, map_dir = mapped["manifold"]
    ws = map_dir.parent
    oid = yaml.safe_load((dive / "objects.yaml").read_text())["objects"][0]["id"]
    result = run_cli("model", dive, "--out", ws, "--object", oid)
    assert result.exit_code == 0, result.stderr
    m = json.loads((ws / "model" / "metrics.json").read_text())
    assert m["fscore"]["0.1"] >= 0.7, m
    assert m["truth_samples_seen"] > 1000 and m["placement_error_m"] < 0.5
    for name in ("model.glb", "model.obj", "model.ply", "returns.ply"):
        assert (ws / "model" / name).exists(), name
    assert len(trimesh.load(ws / "model" / "model.ply").faces) > 0.9 * m["triangles"]


@pytest.mark.skipif(not REALDATA.exists(), reason=f"the real-data folder is not at {REALDATA}")
def test_a_real_seabed_mesh_lies_on_the_files_soundings(tmp_path):
    path = REALDATA / "kmall" / "em2042_6pings.kmall"
    result = run_cli("model", path, "--out", tmp_path, "--resolution", "0.2")
    assert result.exit_code == 0, result.stderr
    vertices = trimesh.load(tmp_path / "model" / "model.ply").vertices
    with SurveyLog(path) as survey:
        soundings = np.concatenate(list(survey.soundings()))
    distance, _ = cKDTree(soundings).query(vertices)
    assert np.median(distance) <= 1.0 and np.percentile(distance, 95) <= 1.0
    m = json.loads((tmp_path / "model" / "metrics.json").read_text())
    assert m["georef"]["crs"] == "EPSG:32631" and m["triangles"] > 100


def test_no_range_topic_and_returns_without_a_pose_are_one_line(tmp_path):
    silent = write_survey_log(tmp_path / "silent.mcap", with_sonar=False)
    assert_clean_error(run_cli("model", silent, "--out", tmp_path / "a"), "no sonar topic")
    lost = write_survey_log(tmp_path / "lost.mcap", nav_times=np.arange(100.0, 110.0, 0.1))  # navigation after the pings
    assert_clean_error(run_cli("model", lost, "--out", tmp_path / "b"), "without navigation")


def test_the_breakwater_scanning_dive_from_the_laser_scanner(mapped, tmp_path):
    """plan scan's first views of a block on the survey's map, flown by the simulator with its laser scanner (a
    dive of another seed than the survey's), then modelled from the scanner's sweeps alone."""
    _, map_dir = mapped["breakwater"]
    ws = map_dir.parent
    short = tmp_path / "plan.yaml"
    short.write_text(yaml.safe_dump({"plan": {"scan": {"max_views": 8, "min_gain": 0.0}}}))  # its first 8 views
    result = run_cli("plan", "scan", ws, "--object", "block_2", "--config", short)
    assert result.exit_code == 0, result.stderr
    dive = tmp_path / "scan"
    result = run_cli("simulate", "--out", dive, "--scene", "breakwater", "--seed", "11", "--no-photo", "--no-survey",
                     "--ping-rate", "2", "--mission", ws / "plan" / "scan_block_2" / "mission.yaml")
    assert result.exit_code == 0, result.stderr
    out = tmp_path / "ws"
    result = run_cli("model", dive, "--out", out, "--object", "block_2", "--sonar-topic", "/scanner/points")
    assert result.exit_code == 0, result.stderr
    m = json.loads((out / "model" / "metrics.json").read_text())
    assert m["fscore"]["0.05"] >= 0.85 and m["fscore"]["0.1"] >= 0.95, m
    assert m["registration"]["sweeps"] == 8 and m["registration"]["pairs"] >= 7
    assert m["truth_samples_seen"] > 100_000
