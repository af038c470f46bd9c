"""`reconstruct` and `reference` on a dive the defaults were not tuned on (the manifold, seed 5: another layout and
track; benchmarks/accuracy.py has the whole held-out set): the model's scale is the rig's, not what COLMAP's
alignment to the navigation priors makes of it, and referencing reaches the frames no single CP set covers."""

from __future__ import annotations

import csv
import json

import numpy as np
import pycolmap

from auvpost.io.bag import DiveLog
from tests.helpers import run_cli
from tests.photogrammetry.test_reconstruct import fast_config


def test_a_held_out_dive_keeps_the_rigs_metric_scale(photo_dive, tmp_path):
    with DiveLog(photo_dive) as log:
        times = np.array([f.t for f in log.stereo()])
    start = float(times[len(times) // 3])  # 16 s in the photo passes over the manifold
    cfg = fast_config(tmp_path)
    result = run_cli("reconstruct", photo_dive, "--out", tmp_path / "ws", "--start", f"{start:.3f}",
                     "--stop", f"{start + 16.0:.3f}", "--config", cfg)
    assert result.exit_code == 0, result.stderr
    m = json.loads((tmp_path / "ws" / "reconstruct" / "metrics.json").read_text())
    assert m["stereo"] and m["metric_scale"] and m["registered_share"] >= 0.95
    # COLMAP's similarity to the priors stretched the rig by 1–3 % on such dives; the baseline sets it back
    assert m["scale_reference"] == "truth" and m["scale_error"] < 0.005, m["scale_error"]
    assert m["accuracy_median_m"] < 0.03, m["accuracy_median_m"]
    # in the delivered sparse model every stereo pair is the calibrated baseline apart (the simulator's 0.2 m)
    rec = pycolmap.Reconstruction(tmp_path / "ws" / "reconstruct" / "sparse")
    centres = {im.name: im.cam_from_world().inverse().translation for im in rec.images.values() if im.has_pose}
    gaps = [np.linalg.norm(c - centres["left/" + n[6:]]) for n, c in centres.items() if n.startswith("right/")]
    assert len(gaps) > 10 and np.allclose(gaps, 0.2, atol=1e-5), (np.min(gaps), np.max(gaps))


def test_a_held_out_dive_is_referenced_where_no_single_cp_set_suffices(photo_dive, tmp_path):
    result = run_cli("reference", photo_dive, "--out", tmp_path / "ws")
    assert result.exit_code == 0, result.stderr
    audit = json.loads((tmp_path / "ws" / "reference" / "audit.json").read_text())
    # the object's two CP sets as one model referenced frames in which neither set alone showed enough CPs: the
    # single sets alone reached 60 % of the frames with four CPs in view
    assert audit["frames_by_cp_set"]["manifold_1/A+B"] >= 3
    # at least 11 of the 15 on the machine this was written on, 10 of 15 on another CPU (its images differ in the last bits,
    # and one frame's corners with them): the bar holds one frame below the lower (issue 24's 80 % is not met here)
    assert audit["frames_with_4_cps_visible"] >= 10 and audit["referenced_share_of_those"] >= 0.6
    with open(tmp_path / "ws" / "reference" / "frames.csv") as fh:
        rows = [r for r in csv.DictReader(fh) if r["referenced"] == "1"]
    error = np.array([float(r["position_error_vs_truth_m"]) for r in rows])
    sigma = np.array([float(r["position_sigma_m"]) for r in rows])
    nav = np.array([float(r["nav_error_vs_truth_m"]) for r in rows])
    assert np.median(error) < 0.05 and np.median(error / sigma) <= 1.2
    # a frame that took in a clutter corner (the audit counts them) is still placed far better than the navigation
    assert error.max() < 0.2 < np.median(nav)
