"""`auvpost reconstruct` on a dive the defaults were not tuned on (the manifold, seed 5: another layout and
track): the model's scale is the rig's, not what COLMAP's alignment to the navigation priors makes of it
(benchmarks/accuracy.py has the whole held-out set)."""

from __future__ import annotations

import json

import numpy as np
import pycolmap
import yaml

from auvpost.io.bag import DiveLog
from tests.helpers import run_cli
from tests.photogrammetry.test_reconstruct import FAST


def test_a_held_out_dive_keeps_the_rigs_metric_scale(photo_dive, tmp_path):
    with DiveLog(photo_dive) as log:
        times = np.array([f.t for f in log.stereo()])
    start = float(times[len(times) // 3])  # 16 s in the photo passes over the manifold
    cfg = tmp_path / "fast.yaml"
    cfg.write_text(yaml.safe_dump(FAST))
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
