"""`auvpost run`: declared pipelines over dives — validation, skips, failures, kill and resume, engines."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest
import yaml

from tests.conftest import REPO, SAMPLE
from tests.helpers import assert_clean_error, run_cli, workspace_outputs as outputs



def test_validation_reports_every_problem(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("stages:\n  - type: mapp\n  - type: map\n    options: {resolutoin: 1}\n"
                   "  - {type: map, tag: m2, options: {resolution: fine}}\n")
    result = run_cli("run", bad, "--validate")
    assert result.exit_code == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 3 and all(line.startswith("error:") for line in lines)
    assert "unknown type 'mapp'" in lines[0] and "resolutoin" in lines[1] and "expected float" in lines[2]
    assert "Traceback" not in result.stderr
    corrupt = tmp_path / "corrupt.yaml"
    corrupt.write_text("stages: [unclosed\n")
    assert_clean_error(run_cli("run", corrupt, "--validate"), "not valid YAML")
    for pipe in sorted((REPO / "pipelines").glob("*.yaml")):
        ok = run_cli("run", pipe, "--validate")
        assert ok.exit_code == 0 and "valid" in ok.stdout, (pipe, ok.stderr)
    assert_clean_error(run_cli("run", REPO / "pipelines" / "survey.yaml", tmp_path / "no_dive", "--out", tmp_path / "o"),
                       "does not exist")
    assert_clean_error(run_cli("run", REPO / "pipelines" / "survey.yaml", SAMPLE, "--out", tmp_path / "o",
                               "--set", "nope.resolution=1"), "--set")


def test_unreachable_scheduler(tmp_path):
    result = run_cli("run", REPO / "pipelines" / "survey.yaml", SAMPLE, "--out", tmp_path, "--engine", "dask",
                     "--scheduler", "tcp://127.0.0.1:9")
    assert_clean_error(result, "cannot reach the Dask scheduler")


def test_sample_pipeline_skips_forces_and_restarts_from_a_stage(tmp_path):
    # the inspection chain without its models (tests/report runs all of it once): the runner's behaviour, in seconds
    spec = yaml.safe_load((REPO / "pipelines" / "inspection.yaml").read_text())
    spec["stages"] = [s for s in spec["stages"] if s["type"] not in ("reconstruct", "model")]
    next(s for s in spec["stages"] if s["type"] == "report")["options"] = {"views": False}  # figures: seconds, not tens
    pipe = tmp_path / "inspection_without_model.yaml"
    pipe.write_text(yaml.safe_dump(spec))
    first = run_cli("run", pipe, SAMPLE, "--out", tmp_path)
    assert first.exit_code == 0, first.stderr
    summary = json.loads((tmp_path / "run_summary.json").read_text())
    assert [s["status"] for s in summary["dives"][0]["stages"]] == ["done"] * 6
    assert (tmp_path / "pipeline.resolved.yaml").exists()
    ws = tmp_path / "manifold"
    assert json.loads((ws / "plan" / "photo_manifold_1" / "summary.json").read_text())["check"]["ok"]
    assert "manifold_1" in json.loads((ws / "plan" / "coverage" / "coverage.json").read_text())["objects"]
    assert json.loads((ws / "reference" / "audit.json").read_text())["frames_referenced"] > 0
    assert "Navigation audit" in (ws / "report" / "report.html").read_text()
    detections = json.loads((tmp_path / "manifold" / "map" / "detections.json").read_text())["detections"]
    assert [d["matched_object"] for d in detections] == ["manifold_1"]
    assert run_cli("run", pipe, SAMPLE, "--out", tmp_path).exit_code == 0
    assert [s["status"] for s in json.loads((tmp_path / "run_summary.json").read_text())["dives"][0]["stages"]] == ["skipped"] * 6
    assert run_cli("run", pipe, SAMPLE, "--out", tmp_path, "--from", "map").exit_code == 0
    assert [s["status"] for s in json.loads((tmp_path / "run_summary.json").read_text())["dives"][0]["stages"]] == ["skipped"] + ["done"] * 5
    changed = run_cli("run", pipe, SAMPLE, "--out", tmp_path, "--set", "map.resolution=0.25")
    assert changed.exit_code == 0
    assert json.loads((tmp_path / "manifold" / "map" / "summary.json").read_text())["resolution"] == 0.25


def test_a_failing_dive_does_not_stop_the_others(tmp_path, survey_dives):
    broken = tmp_path / "broken"
    broken.mkdir()
    data = (survey_dives["flat"] / "dive.mcap").read_bytes()
    (broken / "dive.mcap").write_bytes(data[: len(data) // 3])
    result = run_cli("run", REPO / "pipelines" / "survey.yaml", broken, survey_dives["flat"], "--out", tmp_path / "out",
                     "--set", "map.resolution=0.25")
    assert result.exit_code == 1
    dives = {d["dive"]: [s["status"] for s in d["stages"]] for d in json.loads((tmp_path / "out" / "run_summary.json").read_text())["dives"]}
    assert dives == {"broken": ["failed", "not run"], "flat": ["done", "done"]}
    assert "error: broken: ingest:" in result.stderr and "Traceback" not in result.stderr


def test_killed_run_resumes_and_matches_an_uninterrupted_one(tmp_path, survey_dives):
    dive = survey_dives["manifold"]
    args = [sys.executable, "-m", "auvpost.cli.main", "--quiet", "run", str(REPO / "pipelines" / "survey.yaml"), str(dive)]
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    subprocess.run(args + ["--out", str(tmp_path / "clean")], check=True, env=env, capture_output=True)
    killed = tmp_path / "killed"
    proc = subprocess.Popen(args + ["--out", str(killed)], env=env, start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    partial = killed / dive.name / ".map.partial"
    deadline = time.time() + 120
    while not partial.exists() and time.time() < deadline and proc.poll() is None:
        time.sleep(0.05)
    assert partial.exists(), "the run finished before it could be killed"
    time.sleep(0.5)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    assert not (killed / dive.name / "map").exists()  # nothing half-written in place
    resumed = subprocess.run(args + ["--out", str(killed)], env=env, capture_output=True, text=True)
    assert resumed.returncode == 0, resumed.stderr
    stages = json.loads((killed / "run_summary.json").read_text())["dives"][0]["stages"]
    assert [s["status"] for s in stages] == ["skipped", "done"]  # only the unfinished stage is redone
    assert outputs(killed / dive.name) == outputs(tmp_path / "clean" / dive.name)


@pytest.mark.parametrize("engine", ["dask", "process"])
def test_parallel_engines_give_the_serial_outputs(tmp_path, survey_dives, engine):
    dives = [survey_dives["flat"], survey_dives["manifold"]]
    pipe = REPO / "pipelines" / "survey.yaml"
    serial = run_cli("run", pipe, *dives, "--out", tmp_path / "serial", "--set", "map.resolution=0.2")
    assert serial.exit_code == 0, serial.stderr
    extra = ["--memory-limit", "3GiB"] if engine == "dask" else []
    parallel = run_cli("run", pipe, *dives, "--out", tmp_path / engine, "--set", "map.resolution=0.2", "--engine", engine,
                       "--workers", "2", *extra)
    assert parallel.exit_code == 0, parallel.stderr
    for d in dives:
        assert outputs(tmp_path / engine / d.name) == outputs(tmp_path / "serial" / d.name)
