"""The CLI's one error boundary: auvpost's own errors one line and exit 2; anything else one line naming the saved
traceback and exit 70; a campaign records a failed dive and goes on with the others."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import yaml

from auvpost.cli import main as cli
from auvpost.pipeline import stages
from tests.conftest import REPO, SAMPLE
from tests.helpers import assert_clean_error, run_cli, write_sonar_image_log, write_survey_log


def _objects(tmp_path: Path, change) -> Path:
    data = yaml.safe_load((SAMPLE / "objects.yaml").read_text())
    change(data["objects"][0])
    path = tmp_path / "objects.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_object_file_numbers_are_checked(tmp_path):
    sigma = _objects(tmp_path, lambda o: o.update(position_sigma="half a metre"))
    assert_clean_error(run_cli("reference", SAMPLE, "--out", tmp_path / "a", "--objects", sigma), "position_sigma")
    number = _objects(tmp_path, lambda o: o["cp_sets"][0]["points"].update({"seven": [0, 0, 0]}))
    assert_clean_error(run_cli("reference", SAMPLE, "--out", tmp_path / "b", "--objects", number), "CP numbers are integers")


def test_truth_folder_is_checked(tmp_path):
    assert_clean_error(run_cli("reference", SAMPLE, "--out", tmp_path / "a", "--truth", tmp_path / "nonexistent"),
                       "does not exist")
    partial = tmp_path / "truth"
    partial.mkdir()
    (partial / "trajectory.csv").write_text((SAMPLE / "truth" / "trajectory.csv").read_text())
    assert_clean_error(run_cli("reference", SAMPLE, "--out", tmp_path / "b", "--truth", partial), "has no objects.json")


def test_corrupt_voxel_map(tmp_path, mapped):
    dive, map_dir = mapped["manifold"]
    ws = tmp_path / "ws"
    (ws / "map").mkdir(parents=True)
    for f in map_dir.iterdir():
        if f.is_file():
            (ws / "map" / f.name).write_bytes(f.read_bytes())
    (ws / "map" / "voxels.npz").write_bytes(b"PK\x03\x04 not a zip archive")
    assert_clean_error(run_cli("plan", "photo", ws, "--object", "manifold_1"), "cannot read voxel map")


def test_tour_object_with_nothing_to_visit(tmp_path):
    bare = _objects(tmp_path, lambda o: (o.pop("cp_sets"), o.pop("targets", None)))
    assert_clean_error(run_cli("plan", "tour", tmp_path / "ws", "--objects", bare), "neither CP sets nor targets")


def test_sonar_image_with_no_range_bins(tmp_path):
    log = write_sonar_image_log(tmp_path / "fls.mcap", bins=np.zeros(0))
    assert_clean_error(run_cli("map", log, "--out", tmp_path / "ws"), "topic /fls/image")
    assert not (tmp_path / "ws" / "map").exists()


def test_option_ranges_name_the_option(tmp_path):
    log = write_survey_log(tmp_path / "ok.mcap")
    for value in ("0", "-0.1", "nan"):
        assert_clean_error(run_cli("map", log, "--out", tmp_path / "ws", "--resolution", value), "map.resolution must be > 0")
    assert_clean_error(run_cli("simulate", "--out", tmp_path / "sim", "--duration", "-5"), "sim.duration must be > 0")
    assert_clean_error(run_cli("simulate", "--out", tmp_path / "sim", "--beams", "0"), "sim.mbes.beams must be > 0")
    assert_clean_error(run_cli("reference", SAMPLE, "--out", tmp_path / "ws", "--start", "-3"), "reference.start must be ≥ 0")
    assert_clean_error(run_cli("run", REPO / "pipelines" / "survey.yaml", "--validate", "--set", "map.resolution=0"),
                       "map.resolution must be > 0")
    assert not (tmp_path / "ws").exists() and not (tmp_path / "sim").exists()


def _boom(*args, **kwargs):
    raise ZeroDivisionError("a deliberate bug")


def test_a_bug_is_one_line_exit_70_and_a_saved_traceback(tmp_path, monkeypatch):
    import auvpost.mapping.action

    monkeypatch.setattr(auvpost.mapping.action, "run", _boom)
    log = write_survey_log(tmp_path / "ok.mcap")
    result = run_cli("map", log, "--out", tmp_path / "ws")
    assert result.exit_code == cli.EXIT_BUG, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("internal error: ZeroDivisionError: a deliberate bug (a bug;")
    assert "Traceback" not in result.stderr + result.stdout
    saved = (tmp_path / "ws" / "error.log").read_text()
    assert "Traceback" in saved and "_boom" in saved
    debug = run_cli("--debug", "map", log, "--out", tmp_path / "ws")
    assert debug.exit_code == 1 and isinstance(debug.exception, ZeroDivisionError)  # raised, not turned into 70


def test_a_campaign_records_a_failed_dive_and_goes_on(tmp_path, monkeypatch):
    good = write_survey_log(tmp_path / "good.mcap")
    buggy = write_survey_log(tmp_path / "buggy.mcap")
    blocked = write_survey_log(tmp_path / "blocked.mcap")
    out = tmp_path / "out"
    out.mkdir()
    (out / "blocked").write_text("a file where the dive's workspace folder would go")
    real = stages.STAGES["map"]

    def map_unless_buggy(dive, ws, cfg, force=False):
        if dive.log.stem == "buggy":
            raise KeyError("a deliberate bug")
        return real.action(dive, ws, cfg, force=force)

    monkeypatch.setitem(stages.STAGES, "map", dataclasses.replace(real, action=map_unless_buggy))
    result = run_cli("--quiet", "run", REPO / "pipelines" / "survey.yaml", good, buggy, blocked, "--out", out)
    assert result.exit_code == 1, result.stderr
    summary = json.loads((out / "run_summary.json").read_text())
    status = {d["dive"]: {s["stage"]: (s["status"], s["error"]) for s in d["stages"]} for d in summary["dives"]}
    assert status["good"]["map"][0] in ("done", "skipped")
    assert status["buggy"]["map"][0] == "failed" and "internal error: KeyError" in status["buggy"]["map"][1]
    assert (out / "buggy" / "error.log").exists()
    assert all(s == "failed" for s, _ in status["blocked"].values()) and "is a file" in status["blocked"]["map"][1]
    assert "Traceback" not in result.stderr + result.stdout


def test_a_dead_worker_fails_its_dive_only(tmp_path):
    """A process or Dask worker that dies (killed, out of memory) takes its dive with it, reported, not lost."""
    from concurrent.futures import Future
    from concurrent.futures.process import BrokenProcessPool

    from auvpost.pipeline.runner import DiveOutcome, _collect
    from auvpost.pipeline.spec import load_pipeline

    pipeline = load_pipeline(REPO / "pipelines" / "survey.yaml")
    finished, died = Future(), Future()
    finished.set_result(DiveOutcome("a", str(tmp_path / "a")))
    died.set_exception(BrokenProcessPool("a child process terminated abruptly"))
    args = [(pipeline, str(tmp_path / d), str(tmp_path), False, None) for d in ("a", "b")]
    outcomes = _collect(pipeline, args, [finished, died])
    assert [o.dive for o in outcomes] == ["a", "b"] and not outcomes[0].failed
    assert outcomes[1].failed and all("its worker failed: BrokenProcessPool" in s.error for s in outcomes[1].stages)
