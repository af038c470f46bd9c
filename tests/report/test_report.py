"""The report: self-contained HTML that headless Chromium opens without console errors and shows."""

from __future__ import annotations

import base64
import json
import re
import shutil
import subprocess

import cv2

from tests.conftest import REPO, SAMPLE
from tests.helpers import assert_clean_error, run_cli

CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync",
                  "--enable-logging=stderr", "--v=0"]


def _screenshot(page, tmp_path):
    chromium = shutil.which("chromium")
    assert chromium, "chromium is installed by the set-up (make test)"
    shot = tmp_path / "shot.png"
    proc = subprocess.run([chromium, *CHROMIUM_FLAGS, f"--user-data-dir={tmp_path / 'profile'}", f"--screenshot={shot}",
                           "--window-size=1200,1600", page.as_uri()], capture_output=True, text=True, timeout=120)
    return proc, cv2.imread(str(shot))


def test_inspection_report_opens_offline_and_is_not_blank(tmp_path):
    result = run_cli("run", REPO / "pipelines" / "inspection.yaml", SAMPLE, "--out", tmp_path / "runs")
    assert result.exit_code == 0, result.stderr
    page = tmp_path / "runs" / "manifold" / "report" / "report.html"
    assert result.stdout.strip().splitlines()[-1] == f"report: {page}"
    text = page.read_text()
    assert not re.search(r"""(src|href)=["']?(https?:)?//""", text)  # nothing fetched: it works offline
    assert "<script" not in text
    proc, img = _screenshot(page, tmp_path)
    assert proc.returncode == 0, proc.stderr
    console = [line for line in proc.stderr.splitlines() if "CONSOLE" in line or "Uncaught" in line or "Failed to load" in line]
    assert console == []
    assert img is not None and img.shape[:2] == (1600, 1200)
    assert img.std() > 20 and (img < 128).mean() > 0.01  # text and figures, not a blank page
    report = json.loads((page.parent / "report.json").read_text())
    (dive,) = report["dives"]
    assert {"trajectory", "elevation", "information", "occupancy slices", "timings", "navigation error", "plans"} <= set(dive["figures"])
    assert 0 < dive["coverage"]["manifold_1"]["camera_seen"] <= 1 and dive["plans"]["photo_manifold_1"]["check_ok"]
    assert "Coverage audit" in text and "Plans for the next dive" in text
    png = base64.b64decode(dive["figures"]["elevation"])
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    assert [d["matched_object"] for d in dive["detections"]] == ["manifold_1"]
    assert dive["nav_error_vs_truth_m"]["median"] < 0.5


def test_campaign_report_compares_dives(tmp_path, survey_dives):
    dives = [survey_dives["flat"], survey_dives["manifold"]]
    assert run_cli("run", REPO / "pipelines" / "survey.yaml", *dives, "--out", tmp_path / "runs",
                   "--set", "map.resolution=0.25").exit_code == 0
    result = run_cli("report", tmp_path / "runs" / "flat", tmp_path / "runs" / "manifold", "--out", tmp_path / "campaign")
    assert result.exit_code == 0, result.stderr
    page = tmp_path / "campaign" / "report" / "report.html"
    assert result.stdout.strip() == str(page)
    text = page.read_text()
    assert "Campaign" in text and "slab_1" in text and "manifold_1" in text
    assert_clean_error(run_cli("report", tmp_path / "nowhere", "--out", tmp_path / "x"), "does not exist")
    empty = tmp_path / "empty"
    empty.mkdir()
    assert_clean_error(run_cli("report", empty, "--out", tmp_path / "x"), "nothing to report")
