"""Faults: `kill -9` at random moments of `map`, `run` and `reconstruct` (nothing half-written ever visible under
its final name, and the rerun gives the uninterrupted outputs), a full disk (a clean error naming the path, the
finished steps intact) and a read-only input folder (it works; inputs are never written).

AUVPOST_FAULT_TRIALS sets the kills per command (3 here; the long run in docs/reliability.md)."""

from __future__ import annotations

import contextlib
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from tests.conftest import REPO, SAMPLE
from tests.helpers import assert_clean_error, run_cli, workspace_outputs, write_survey_log

FAULT_TRIALS = int(os.environ.get("AUVPOST_FAULT_TRIALS", "3"))
ENV = {**os.environ, "PYTHONPATH": str(REPO)}
SURVEY = REPO / "pipelines" / "survey.yaml"


def _command(*args) -> list[str]:
    return [sys.executable, "-m", "auvpost.cli.main", "--quiet", *map(str, args)]


def _visible(root: Path) -> list[Path]:
    """Files a user sees under their final names: none of the path's parts is hidden (staging, temporary)."""
    return sorted(p for p in root.rglob("*") if p.is_file() and not any(part.startswith(".") for part in p.relative_to(root).parts))


def _run(command: list[str]) -> tuple[float, str]:
    """(seconds, what it wrote to the terminal's stderr) of a command that must succeed."""
    t0 = time.perf_counter()
    done = subprocess.run(command, env=ENV, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    return time.perf_counter() - t0, done.stderr


def kill_trials(command: list[str], clean: Path, root: Path, trials: int, seed: int, check_visible, check_rerun
                ) -> tuple[int, str]:
    """Run command --out clean uninterrupted; then `trials` times: start it on a fresh folder, SIGKILL its process
    group at a random moment of its run, check what is visible, rerun it to the end and compare. Returns how many
    trials were really killed (a kill after the end counts as a clean run) and the clean run's stderr."""
    duration, stderr = _run(command + ["--out", str(clean)])
    rng = np.random.default_rng(seed)
    killed = 0
    for k in range(trials):
        out = root / f"trial_{k}"
        proc = subprocess.Popen(command + ["--out", str(out)], env=ENV, start_new_session=True,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            proc.wait(timeout=rng.uniform(0.2, 1.0) * duration)
        except subprocess.TimeoutExpired:
            with contextlib.suppress(ProcessLookupError):  # it may end in between
                os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
            killed += 1
        if out.exists():
            check_visible(out, clean)
        _run(command + ["--out", str(out)])
        check_rerun(out, clean)
    return killed, stderr


def _same_as_clean(out: Path, clean: Path) -> None:
    """Every visible file is complete: the uninterrupted run's file (timing fields aside)."""
    want = workspace_outputs(clean)
    got = workspace_outputs(out)
    for path in _visible(out):
        rel = str(path.relative_to(out))
        if path.name == "run_summary.json":
            json.loads(path.read_text())  # written atomically: whole JSON, or absent
            continue
        assert rel in want and got[rel] == want[rel], rel


def _rerun_identical(out: Path, clean: Path) -> None:
    want = workspace_outputs(clean)
    got = workspace_outputs(out)
    for summary in ("run_summary.json",):  # stage times differ; the statuses and errors must not
        if summary in want:
            strip = lambda d: [[(s["stage"], s["error"]) for s in dive["stages"]] for dive in d["dives"]]  # noqa: E731
            assert strip(json.loads(got.pop(summary))) == strip(json.loads(want.pop(summary)))
    assert got == want


@pytest.fixture(scope="module")
def survey_log(tmp_path_factory) -> Path:
    return write_survey_log(tmp_path_factory.mktemp("faults") / "dive.mcap", pings=300, beams=128)


def test_killed_map_leaves_nothing_half_written_and_reruns_identically(survey_log, tmp_path):
    killed = kill_trials(_command("map", survey_log, "--resolution", "0.1"), tmp_path / "clean", tmp_path, FAULT_TRIALS,
                         seed=1, check_visible=_same_as_clean, check_rerun=_rerun_identical)[0]
    assert killed >= 1


def test_killed_pipeline_run_resumes_identically(survey_log, tmp_path):
    killed = kill_trials(_command("run", SURVEY, survey_log), tmp_path / "clean", tmp_path, FAULT_TRIALS,
                         seed=2, check_visible=_same_as_clean, check_rerun=_rerun_identical)[0]
    assert killed >= 1


def test_killed_reconstruct_leaves_nothing_half_written(tmp_path):
    """SfM (multi-threaded COLMAP) does not repeat its poses to the bit, so the rerun is compared by its file set and
    its registration, not byte for byte; the visible files are whole (the step appears at once, by a rename)."""
    fast = tmp_path / "fast.yaml"
    # the step's atomicity, not its accuracy: the cheapest settings that still run every stage (SfM, dense, texture)
    fast.write_text(yaml.safe_dump({"reconstruct": {"sift_max_features": 1024, "sift_first_octave": 0,
                                                    "spatial_neighbors": 10, "sgbm_mode": "three_way",
                                                    "motion_stereo": False, "right_depth": False,
                                                    "target_triangles": 20000, "texture_size": 512}}))
    command = _command("reconstruct", SAMPLE, "--start", "150", "--stop", "154", "--config", fast)

    def delivered(ws: Path) -> set[str]:
        """The step's files but its work/ folder (COLMAP writes as many sparse/N as it finds models)."""
        return {str(p.relative_to(ws)) for p in _visible(ws) if not str(p.relative_to(ws)).startswith("reconstruct/work/")}

    def whole(out: Path, clean: Path) -> None:
        """The step's folder is there with every file of the uninterrupted run, or not there at all."""
        visible = delivered(out) - {"error.log"}
        assert visible in (set(), delivered(clean)), visible ^ delivered(clean)
        if visible:
            json.loads((out / "reconstruct" / "metrics.json").read_text())

    def rerun(out: Path, clean: Path) -> None:
        assert delivered(out) == delivered(clean)
        got, want = (json.loads((d / "reconstruct" / "metrics.json").read_text()) for d in (out, clean))
        assert got["images_registered"] == want["images_registered"]
        assert abs(got["scale_error"] - want["scale_error"]) < 0.01

    killed, stderr = kill_trials(command, tmp_path / "clean", tmp_path, max(1, FAULT_TRIALS // 3), seed=3,
                                 check_visible=whole, check_rerun=rerun)
    assert killed >= 1
    # COLMAP's own log (glog lines: severity letter, date, time) is in the step's log file, not on the terminal
    glog = re.compile(r"^[IWEF]\d{8} \d\d:\d\d:\d\d", re.M)
    assert not glog.search(stderr), stderr[:500]
    assert len(glog.findall((tmp_path / "clean" / "reconstruct" / "work" / "colmap.log").read_text())) > 10


@contextlib.contextmanager
def _mounted(target: Path, *options: str):
    """A mount (root, as the set-up runs) for the length of the block."""
    target.mkdir(parents=True, exist_ok=True)
    subprocess.run(["mount", *options, str(target)], check=True, capture_output=True)
    try:
        yield target
    finally:
        subprocess.run(["umount", "-l", str(target)], check=True, capture_output=True)


def test_a_full_disk_is_one_clean_error_and_keeps_the_finished_steps(survey_log, tmp_path):
    clean = tmp_path / "clean"
    assert run_cli("--quiet", "run", SURVEY, survey_log, "--out", clean).exit_code == 0
    ingest_size = sum(p.stat().st_size for p in (clean / "dive" / "ingest").rglob("*") if p.is_file())
    map_size = sum(p.stat().st_size for p in (clean / "dive" / "map").rglob("*") if p.is_file())
    size_kib = (ingest_size + 256 * 1024) // 1024  # the ingest step fits, the map (MiBs) does not
    assert map_size > 4 * size_kib * 1024
    with _mounted(tmp_path / "small", "-t", "tmpfs", "-o", f"size={size_kib}k", "tmpfs") as disk:
        result = run_cli("--quiet", "run", SURVEY, survey_log, "--out", disk)
        assert result.exit_code == 1, result.stderr
        stages = {s["stage"]: s for s in json.loads((disk / "run_summary.json").read_text())["dives"][0]["stages"]}
        assert stages["ingest"]["status"] == "done" and stages["map"]["status"] == "failed"
        assert "no space left on the device" in stages["map"]["error"] and str(disk) in stages["map"]["error"]
        assert workspace_outputs(disk / "dive" / "ingest") == workspace_outputs(clean / "dive" / "ingest")
        assert not (disk / "dive" / "map").exists() and not list((disk / "dive").glob(".*partial"))
        assert_clean_error(run_cli("map", survey_log, "--out", disk / "single"), "no space left on the device")
        assert "Traceback" not in result.stderr


def test_a_read_only_input_folder_works_and_is_untouched(survey_log, tmp_path):
    dive = tmp_path / "dive"
    dive.mkdir()
    shutil.copy(survey_log, dive / "dive.mcap")
    before = {p.name: (p.stat().st_size, p.stat().st_mtime_ns) for p in dive.iterdir()}
    with _mounted(tmp_path / "ro", "--bind", "-o", "ro", str(dive)) as ro:
        with pytest.raises(OSError):
            (ro / "probe").write_text("")  # really read-only, even for root
        result = run_cli("--quiet", "run", SURVEY, ro, "--out", tmp_path / "out")
        assert result.exit_code == 0, result.stderr
    assert {p.name: (p.stat().st_size, p.stat().st_mtime_ns) for p in dive.iterdir()} == before
    assert workspace_outputs(tmp_path / "out" / "ro" / "map")


def test_a_dying_dask_worker_loses_no_dive(survey_log, tmp_path):
    """SIGKILL every Dask worker while they map: each dive is retried on a restarted worker or reported failed in
    run_summary.json, never missing; the rerun then finishes every dive."""
    import psutil

    dives = []
    for name in ("one", "two"):
        (tmp_path / name).mkdir()
        dives.append(shutil.copy(survey_log, tmp_path / name / "dive.mcap"))
    out = tmp_path / "out"
    command = _command("run", SURVEY, *[Path(d).parent for d in dives], "--engine", "dask", "--workers", "2",
                       "--memory-limit", "2GiB", "--out", out)
    proc = subprocess.Popen(command, env=ENV, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True)
    deadline = time.time() + 180
    while time.time() < deadline and proc.poll() is None and not list(out.glob("*/.map.partial")):
        time.sleep(0.05)
    workers = [p for p in psutil.Process(proc.pid).children(recursive=True) if "spawn" in " ".join(p.cmdline())]
    assert workers and proc.poll() is None, "the run finished before a worker could be killed"
    for w in workers:
        with contextlib.suppress(psutil.NoSuchProcess):  # a worker may end in between
            w.kill()
    proc.wait(timeout=600)
    assert proc.returncode in (0, 1), proc.stderr.read()
    summary = json.loads((out / "run_summary.json").read_text())
    assert sorted(d["dive"] for d in summary["dives"]) == ["one", "two"]
    for dive in summary["dives"]:
        for stage in dive["stages"]:
            assert stage["status"] in ("done", "skipped") or stage["error"] or stage["status"] == "not run", stage
    _run(command)
    assert all(s["status"] in ("done", "skipped") for d in json.loads((out / "run_summary.json").read_text())["dives"]
               for s in d["stages"])
