"""`auvpost reference` on the sample dive, measured against the simulator's truth; the model refinement; bad input."""

from __future__ import annotations

import csv
import hashlib
import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from auvpost.io.objects import load_objects
from tests.helpers import assert_clean_error, run_cli

SAMPLE = Path(__file__).resolve().parents[2] / "sample_data" / "manifold"


@pytest.fixture(scope="module")
def referenced(tmp_path_factory):
    """The sample dive referenced once, with the refined model written."""
    ws = tmp_path_factory.mktemp("ref")
    before = hashlib.sha256((SAMPLE / "objects.yaml").read_bytes()).hexdigest()
    result = run_cli("--quiet", "reference", SAMPLE, "--out", ws, "--refine-model", ws / "refined.yaml")
    assert result.exit_code == 0, result.stderr
    assert hashlib.sha256((SAMPLE / "objects.yaml").read_bytes()).hexdigest() == before  # inputs never modified
    audit = json.loads((ws / "reference" / "audit.json").read_text())
    rows = list(csv.DictReader((ws / "reference" / "frames.csv").open()))
    return ws, audit, rows


def test_no_wrong_identification_and_most_frames_with_cps_in_view_referenced(referenced):
    _, audit, rows = referenced
    assert audit["frames_total"] == len(rows) == 83
    assert audit["wrong_identifications"] == 0
    assert audit["frames_with_4_cps_visible"] >= 20
    assert audit["referenced_share_of_those"] >= 0.8
    assert audit["frames_referenced"] >= 25


def test_referenced_position_beats_the_navigation_and_matches_its_error_model(referenced):
    _, audit, rows = referenced
    done = [r for r in rows if r["referenced"] == "1"]
    error = np.array([float(r["position_error_vs_truth_m"]) for r in done])
    nav = np.array([float(r["nav_error_vs_truth_m"]) for r in done])
    sigma = np.array([float(r["position_sigma_m"]) for r in done])
    assert np.median(error) < np.median(nav) / 5
    # the median error is within the stereo error model's prediction (its RMS 3-D σ) at the frames' range
    assert np.median(error / sigma) <= 1.0
    assert audit["position_error_vs_truth_m"]["median"] == pytest.approx(np.median(error), abs=1e-3)
    # the audit's navigation error against the referenced pose tracks the navigation's true error
    assert abs(audit["nav_error_m"]["median"] - audit["nav_error_vs_truth_m"]["median"]) < 0.1
    assert audit["heading_error_vs_truth_deg"]["median"] < 1.0


def test_refined_model_keeps_the_reliable_cps(referenced):
    ws, audit, _ = referenced
    refined = load_objects(ws / "refined.yaml")[0]
    original = load_objects(SAMPLE / "objects.yaml")[0]
    for sid, points in refined.cp_sets.items():
        rates = audit["per_cp_detection_rate"][f"{original.id}/{sid}"]
        assert set(points) <= set(original.cp_sets[sid]) and len(points) >= 3
        assert all(r is None or 0.0 <= r <= 1.0 for r in rates.values())  # a share of the frames with it in view
        kept = [rates[str(n)] or 0.0 for n in points]
        dropped = [rates[str(n)] or 0.0 for n in original.cp_sets[sid] if n not in points]
        assert len(points) == 3 or min(kept) >= 0.5
        assert not dropped or max(dropped) <= min(kept)
        for n in points:
            np.testing.assert_allclose(points[n], original.cp_sets[sid][n])
    data = yaml.safe_load((ws / "refined.yaml").read_text())
    assert "detection_rate" in data["objects"][0]["cp_sets"][0]


def test_rerun_is_skipped(referenced):
    ws, _, _ = referenced
    result = run_cli("--quiet", "reference", SAMPLE, "--out", ws)
    assert result.exit_code == 0 and "skipped" in result.stdout


def test_exhaustive_method_agrees_with_clique_or_reports_its_budget(referenced, tmp_path):
    """The paper's search on real frames (40–90 candidate points) runs out of its check budget, and says so;
    wherever it finishes its CPs are the clique's (the agreement itself is property-tested in test_identify.py)."""
    _, _, rows = referenced
    result = run_cli("--quiet", "reference", SAMPLE, "--out", tmp_path, "--method", "exhaustive",
                     "--start", "178.4", "--stop", "179.6")
    assert result.exit_code == 0, result.stderr
    clique = {r["t"]: r for r in rows}
    out = list(csv.DictReader((tmp_path / "reference" / "frames.csv").open()))
    assert len(out) == 3
    for r in out:
        if r["referenced"] == "1":
            assert r["cps"] == clique[r["t"]]["cps"], r["t"]
        else:
            assert r["reason"] == "exhaustive search hit its check budget"


def test_bad_input_is_one_clear_line(tmp_path):
    data = yaml.safe_load((SAMPLE / "objects.yaml").read_text())
    for obj in data["objects"]:
        obj.pop("cp_sets")
    no_cps = tmp_path / "no_cps.yaml"
    no_cps.write_text(yaml.safe_dump(data))
    assert_clean_error(run_cli("reference", SAMPLE, "--out", tmp_path / "a", "--objects", no_cps), "no CP sets")
    broken = tmp_path / "broken.yaml"
    broken.write_text("objects: [{id: x, position: [0, 0]}]")
    assert_clean_error(run_cli("reference", SAMPLE, "--out", tmp_path / "b", "--objects", broken), "position")
    assert_clean_error(run_cli("reference", SAMPLE, "--out", tmp_path / "c", "--method", "magic"), "magic")
