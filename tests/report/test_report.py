"""The report: self-contained HTML that headless Chromium opens without console errors and shows."""

from __future__ import annotations

import base64
import json
import re
import subprocess

import cv2
import numpy as np
import pytest
import trimesh

from tests.conftest import REPO, SAMPLE
from tests.helpers import assert_clean_error, run_cli
from tests.report.browser import check_page, region_std, static_html

WINDOW = (158.0, 166.0)  # s (header time): a part of the photo passes over the manifold, for the model

def _pdf_pages(pdf):
    info = subprocess.run(["pdfinfo", str(pdf)], capture_output=True, text=True, check=True).stdout
    return int(re.search(r"^Pages:\s+(\d+)", info, re.M).group(1))


@pytest.fixture(scope="module")
def inspection(tmp_path_factory):
    """The main job on the sample dive, its reconstruct on a shortened window of the photo passes (SIFT at the
    images' own size) and its range model textured from 20 photographs (60 by default)."""
    out = tmp_path_factory.mktemp("inspection")
    result = run_cli("run", REPO / "pipelines" / "inspection.yaml", SAMPLE, "--out", out / "runs",
                     "--set", f"reconstruct.start={WINDOW[0]}", "--set", f"reconstruct.stop={WINDOW[1]}",
                     "--set", "reconstruct.sift_first_octave=0", "--set", "model.texture_views=20")
    assert result.exit_code == 0, result.stderr
    return result, out / "runs" / "manifold"


def test_the_main_job_makes_the_model_and_the_report_shows_it(inspection):
    result, ws = inspection
    page = ws / "report" / "report.html"
    assert result.stdout.strip().splitlines()[-1] == f"report: {page}"
    assert (ws / "reconstruct" / "model.glb").stat().st_size > 10_000
    report = json.loads((page.parent / "report.json").read_text())
    (dive,) = report["dives"]
    assert {"trajectory", "elevation", "information", "occupancy slices", "timings", "navigation error", "plans"} <= set(dive["figures"])
    assert set(dive["views"]) == {"3D model", "3D scene"}
    assert 0 < dive["coverage"]["manifold_1"]["camera_seen"] <= 1 and dive["plans"]["photo_manifold_1"]["check_ok"]
    metrics = json.loads((ws / "reconstruct" / "metrics.json").read_text())
    assert dive["model"]["F@0.05 m"] == metrics["fscore"]["0.05"] > 0.5  # the window's model, scored on the truth
    text = page.read_text()
    assert "Coverage audit" in text and "Plans for the next dive" in text and "3D model" in text
    assert f"{metrics['fscore']['0.05']:.3f}" in text
    png = base64.b64decode(dive["figures"]["elevation"])
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    assert [d["matched_object"] for d in dive["detections"]] == ["manifold_1"]
    assert dive["nav_error_vs_truth_m"]["median"] < 0.5
    # the model from the MBES alone, and the photogrammetric one checked against it where both saw the manifold
    ranged = json.loads((ws / "model" / "metrics.json").read_text())
    assert ranged["fscore"]["0.1"] >= 0.7 and ranged["photogrammetry"]["median_distance_m"] <= 0.10
    assert ranged["photogrammetry"]["overlap_share"] > 0.5
    assert ranged["texture_views"] > 5 and ranged["textured_share"] > 0.1  # the photographs on the range model
    image = next(iter(trimesh.load(ws / "model" / "model.glb").geometry.values())).visual.material.baseColorTexture
    assert image is not None and np.asarray(image).std() > 10
    assert dive["range_model"]["vs photogrammetry: median_distance_m"] == ranged["photogrammetry"]["median_distance_m"]


def test_report_opens_offline_with_live_3d_views_and_no_sideways_scroll(inspection, tmp_path):
    _, ws = inspection
    page = ws / "report" / "report.html"
    text = page.read_text()
    assert not re.search(r"""(src|href)=["']?(https?:)?//""", static_html(text))  # nothing fetched: it works offline
    for width in (1280, 1920):
        check = check_page(page, tmp_path, width)
        assert check.errors == [], check.errors
        assert check.scroll_width <= check.client_width, (width, check.scroll_width)  # no horizontal scrollbar
        assert len(check.views) == 2 and len(check.canvases) >= 2
        img = check.screenshot
        assert img is not None and img.shape[1] == width
        for box in check.views:  # every 3D view drew something: not a blank canvas
            assert region_std(img, box) > 10, (width, box)
        assert img.std() > 20 and (img < 128).mean() > 0.01  # text and figures, not a blank page


def test_pdf_has_a_page_per_part_and_a_non_blank_first_page(inspection, tmp_path):
    _, ws = inspection
    result = run_cli("report", ws, "--out", tmp_path / "printed", "--pdf")
    assert result.exit_code == 0, result.stderr
    folder = tmp_path / "printed" / "report"
    pdf = folder / "report.pdf"
    assert pdf.read_bytes()[:5] == b"%PDF-"
    parts = (folder / "report.html").read_text().count("<section class='part'>")
    assert parts >= 8 and _pdf_pages(pdf) >= parts
    subprocess.run(["pdftoppm", "-png", "-r", "50", "-f", "1", "-l", "1", str(pdf), str(tmp_path / "first")], check=True)
    (first,) = tmp_path.glob("first*.png")
    img = cv2.imread(str(first), cv2.IMREAD_GRAYSCALE)
    assert img.std() > 3 and (img < 128).mean() > 0.002  # text on the page (a blank one: σ = 0)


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


def test_pdf_without_chromium_is_a_clear_error_and_writes_nothing(survey_dives, tmp_path, monkeypatch):
    assert run_cli("map", survey_dives["flat"], "--out", tmp_path / "ws", "--resolution", "0.25").exit_code == 0
    monkeypatch.setattr("auvpost.report.action.shutil.which", lambda name: None)
    assert_clean_error(run_cli("report", tmp_path / "ws", "--out", tmp_path / "printed", "--pdf"), "needs Chromium")
    assert not (tmp_path / "printed" / "report").exists()
