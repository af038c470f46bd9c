"""Every file a user writes, damaged or mistyped: its reader accepts it or raises auvpost's own error — never
anything else (which the CLI would report as a bug)."""

from __future__ import annotations

import tempfile
from pathlib import Path

from hypothesis import given

from auvpost.config import load_config
from auvpost.errors import AuvpostError
from auvpost.io.objects import load_objects
from auvpost.photogrammetry.images import load_calibration, load_poses
from auvpost.pipeline.spec import load_pipeline
from auvpost.planning.mission import load_mission
from tests.conftest import REPO, SAMPLE
from tests.fuzz.mutate import damaged, fuzz_settings, yaml_cases

AUVPOST_YAML = """\
ingest: {sonar_max_range: 120.0, max_nav_gap: 2.0, topics: {nav: /nav/odometry}}
map: {resolution: 0.2, p_hit: 0.7, max_range: 50.0, static_pose: null}
reference: {method: clique, min_points: 4}
reconstruct: {correct: true, max_depth: 5.0}
plan: {survey: {altitude: 8.0, overlap: 0.2}}
sim: {scene: flat, seed: 3, duration: 60.0, mbes: {beams: 64}, camera: {width: 320, height: 240}}
"""
CALIBRATION_YAML = """\
width: 640
height: 480
K: [500.0, 0.0, 320.0, 0.0, 500.0, 240.0, 0.0, 0.0, 1.0]
D: [-0.05, 0.01, 0.0, 0.0, 0.0]
baseline: 0.2
"""
MISSION_YAML = """\
format: auvpost-mission-1
frame: map
elements:
  - {motion: transit, path: [[0.0, 0.0, -5.0], [10.0, 0.0, -5.0]], action: none}
  - {motion: photo_pass, path: [[10.0, 0.0, -5.0], [10.0, 10.0, -5.0]], action: target_photography, object: m1,
     cp_set: A, fallback_cp_sets: [B], targets: [t1, t2], view_direction: [0.0, 0.0, -1.0]}
speed: 1.2
"""
POSES_CSV = "name,x,y,z\nimg_000.png,0.0,0.0,-5.0\nimg_001.png,0.5,0.0,-5.0\nimg_002.png,1.0,0.1,-5.1\n"


def _accepts_or_own_error(read, name: str, content: str | bytes) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / name
        path.write_bytes(content if isinstance(content, bytes) else content.encode("utf-8", "surrogateescape"))
        try:
            read(path)
        except AuvpostError:
            pass


def test_the_valid_files_are_valid(tmp_path):
    """The seeds of the fuzzing are accepted as they are (else every case would be a rejection)."""
    for name, text, read in (("auvpost.yaml", AUVPOST_YAML, lambda p: load_config(dive_dir=p.parent)),
                             ("calibration.yaml", CALIBRATION_YAML, load_calibration),
                             ("mission.yaml", MISSION_YAML, load_mission), ("poses.csv", POSES_CSV, load_poses)):
        (tmp_path / name).write_text(text)
        read(tmp_path / name)
    assert load_objects(SAMPLE / "objects.yaml") and load_pipeline(REPO / "pipelines" / "inspection.yaml")


@fuzz_settings
@given(yaml_cases((SAMPLE / "objects.yaml").read_text()))
def test_objects_yaml(text):
    _accepts_or_own_error(load_objects, "objects.yaml", text)


@fuzz_settings
@given(yaml_cases(AUVPOST_YAML))
def test_auvpost_yaml(text):
    _accepts_or_own_error(lambda p: load_config(dive_dir=p.parent), "auvpost.yaml", text)


@fuzz_settings
@given(yaml_cases((REPO / "pipelines" / "inspection.yaml").read_text()))
def test_pipeline_file(text):
    _accepts_or_own_error(load_pipeline, "pipeline.yaml", text)


@fuzz_settings
@given(yaml_cases(CALIBRATION_YAML))
def test_calibration_yaml(text):
    _accepts_or_own_error(load_calibration, "calibration.yaml", text)


@fuzz_settings
@given(yaml_cases(MISSION_YAML))
def test_mission_yaml(text):
    _accepts_or_own_error(load_mission, "mission.yaml", text)


@fuzz_settings
@given(damaged(POSES_CSV.encode()))
def test_poses_csv(data):
    _accepts_or_own_error(load_poses, "poses.csv", data)
