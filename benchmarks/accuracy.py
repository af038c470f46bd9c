"""The held-out accuracy set: dives that differ from the bundled sample in what matters (layout and track, scene,
water, rig and altitude, navigation), each through map, reference and reconstruct, scored against the
simulator's truth; writes docs/accuracy.md.

    .venv/bin/python benchmarks/accuracy.py [NAME ...]     (or: make accuracy)

Every dive is made by `auvpost simulate` with the arguments and config overlay listed in DIVES (printed into the
document), then `auvpost map`, `auvpost reference` and `auvpost reconstruct --object detected` run on it in a
fresh process each, with the defaults (the reconstruct options of pipelines/inspection.yaml). Dives and workspaces
are kept under benchmarks/data/accuracy/ (a rerun reuses finished steps). With names, only those dives run and
the document is not rewritten.

The bars (issue 24), per dive: every object detected within 0.5 m; referencing with no wrong identification, at
least 80 % of the frames with four CPs in view referenced, median error / σ ≤ 1.2; F@2cm ≥ 0.75 (≥ 0.8 on the
default rig) and scale error < 0.5 %. A row that falls short says which bar.
"""

from __future__ import annotations

import csv
import datetime
import json
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import REPO  # noqa: E402

DATA = REPO / "benchmarks" / "data" / "accuracy"
DOC = REPO / "docs" / "accuracy.md"
RECONSTRUCT = {"reconstruct": {"sift_max_features": 2048, "spatial_neighbors": 10}}  # as pipelines/inspection.yaml


@dataclass(frozen=True)
class Dive:
    name: str
    differs: str  # from the sample dive (manifold, seed 7, 640 × 480 rig, 0.2 m baseline, 3 m above the top)
    args: tuple[str, ...]
    sim: dict = field(default_factory=dict)  # overlay of the `sim` config section
    default_rig: bool = True


DIVES = (
    Dive("manifold_31", "another manifold layout, heading and seabed, so another track", ("--scene", "manifold", "--seed", "31")),
    Dive("flat_32", "the flat scene: a low slab", ("--scene", "flat", "--seed", "32")),
    Dive("breakwater_33", "the breakwater: three 8 m concrete blocks", ("--scene", "breakwater", "--seed", "33")),
    Dive("murky_34", "murkier water: attenuation × 2.5, backscatter × 2", ("--scene", "manifold", "--seed", "34"),
         {"camera": {"attenuation": [0.1, 0.125, 0.35], "backscatter": [140.0, 120.0, 40.0]}}),
    Dive("rig_35", "a 1280 × 960 rig with a 0.3 m baseline, flown 2.5 m above the top", ("--scene", "manifold", "--seed", "35"),
         {"camera": {"width": 1280, "height": 960, "baseline": 0.3}, "photo_altitude": 2.5}, default_rig=False),
    Dive("drift_36", "navigation with twice the drift (DVL bias and heading random walk × 2)",
         ("--scene", "manifold", "--seed", "36"), {"nav": {"dvl_bias": 0.008, "heading_drift_deg": 0.01}}),
)


def _auvpost(*args: str) -> None:
    subprocess.run([sys.executable, "-m", "auvpost.cli.main", "--quiet", *args], check=True)


def run_dive(d: Dive) -> dict:
    """Simulate (once), then the three steps (each skipped when up to date); returns the row's figures."""
    folder = DATA / d.name
    folder.mkdir(parents=True, exist_ok=True)
    dive, ws = folder / "dive", folder / "ws"
    sim_yaml = folder / "sim.yaml"
    sim_yaml.write_text(yaml.safe_dump({"sim": d.sim}))
    if not dive.exists():
        _auvpost("simulate", "--out", str(dive), *d.args, "--config", str(sim_yaml))
    rec_yaml = folder / "reconstruct.yaml"
    rec_yaml.write_text(yaml.safe_dump(RECONSTRUCT))
    _auvpost("map", str(dive), "--out", str(ws))
    _auvpost("reference", str(dive), "--out", str(ws))
    _auvpost("reconstruct", str(dive), "--out", str(ws), "--object", "detected", "--config", str(rec_yaml))
    return score(dive, ws, d)


def score(dive: Path, ws: Path, d: Dive) -> dict:
    truth = {o["id"]: np.array(o["centroid"]) for o in json.loads((dive / "truth" / "objects.json").read_text())["objects"]}
    dets = json.loads((ws / "map" / "detections.json").read_text())["detections"]
    centroids = np.array([x["centroid"] for x in dets]).reshape(-1, 3)
    detection = max(float(np.min(np.linalg.norm(centroids - c, axis=1))) if len(centroids) else np.inf
                    for c in truth.values())
    audit = json.loads((ws / "reference" / "audit.json").read_text())
    with open(ws / "reference" / "frames.csv") as fh:
        frames = [r for r in csv.DictReader(fh) if r["referenced"] in ("True", "true", "1")]
    ratios = [float(r["position_error_vs_truth_m"]) / float(r["position_sigma_m"]) for r in frames
              if r["position_error_vs_truth_m"] not in ("", "nan") and float(r["position_sigma_m"]) > 0]
    metrics = json.loads((ws / "reconstruct" / "metrics.json").read_text())
    seconds = sum(json.loads((ws / s / ".done.json").read_text())["seconds"] for s in ("map", "reference", "reconstruct"))
    row = {"dive": d.name, "differs": d.differs, "objects": len(truth), "detection_error_m": detection,
           "referenced_share": audit.get("referenced_share_of_those"), "frames_with_4_cps": audit.get("frames_with_4_cps_visible"),
           "wrong_identifications": audit.get("wrong_identifications"),
           "median_error_over_sigma": float(np.median(ratios)) if ratios else None,
           "fscore": metrics.get("fscore", {}), "scale_error": metrics.get("scale_error"), "seconds": seconds}
    row["short"] = shortfalls(row, d)
    return row


def shortfalls(row: dict, d: Dive) -> list[str]:
    """The bars the row misses."""
    out = []
    if not row["detection_error_m"] <= 0.5:
        out.append(f"detection {row['detection_error_m']:.2f} m > 0.5 m")
    if row["wrong_identifications"]:
        n = row["wrong_identifications"]
        out.append(f"{n} wrong identification{'s' if n != 1 else ''}")
    if row["frames_with_4_cps"]:  # the referencing bars hold where a CP model was in view
        if row["referenced_share"] is None or row["referenced_share"] < 0.8:
            out.append("referenced < 80 %")
        if row["median_error_over_sigma"] is not None and row["median_error_over_sigma"] > 1.2:
            out.append("error / σ > 1.2")
    bar = 0.8 if d.default_rig else 0.75
    if row["fscore"].get("0.02", 0.0) < bar:
        out.append(f"F@2cm < {bar}")
    if row["scale_error"] is None or row["scale_error"] >= 0.005:
        out.append("scale error ≥ 0.5 %")
    return out


def _pct(x) -> str:
    return "–" if x is None else f"{100 * x:.1f} %"


def write_doc(rows: list[dict]) -> None:
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=REPO).stdout.strip()
    when = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    lines = ["# Accuracy on held-out dives", "", f"Run on {when}, commit {commit or 'unknown'}.", "",
             "Written by `make accuracy` (`.venv/bin/python benchmarks/accuracy.py`): each dive differs from the bundled",
             "sample (manifold, seed 7, 640 × 480 rig with a 0.2 m baseline, photo passes 3 m above the top) as its row",
             "says; where a default was tuned or checked on this set, docs/config.md says so. Each is simulated, then",
             "`auvpost map`, `auvpost reference` and `auvpost reconstruct --object detected` run on it with the defaults,",
             "scored against the simulator's truth.",
             "", "| dive | differs from the sample | detection error (m, worst object) | frames with 4 CPs in view: referenced | "
             "wrong identifications | median error / σ | F@1 / 2 / 5 cm | scale error | seconds | bars missed |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in rows:
        f = r["fscore"]
        ratio = "–" if r["median_error_over_sigma"] is None else f"{r['median_error_over_sigma']:.2f}"
        referenced = f"{_pct(r['referenced_share'])} of {r['frames_with_4_cps']}" if r["frames_with_4_cps"] else \
            "no frame with 4 CPs in view"
        lines.append(f"| {r['dive']} | {r['differs']} | {r['detection_error_m']:.2f} ({r['objects']}) | "
                     f"{referenced} | {r['wrong_identifications']} | {ratio} | "
                     f"{f.get('0.01', 0):.3f} / {f.get('0.02', 0):.3f} / {f.get('0.05', 0):.3f} | {_pct(r['scale_error'])} | "
                     f"{r['seconds']:.0f} | {'; '.join(r['short']) or 'none'} |")
    lines += ["", "Bars: every object within 0.5 m; no wrong identification, ≥ 80 % of the frames with four CPs in view",
              "referenced, median error / σ ≤ 1.2 (σ: the RMS 3-D σ the fit predicts); F@2cm ≥ 0.8 on the default rig,",
              "≥ 0.75 on another; scale error < 0.5 %. Seconds: map + reference + reconstruct, from each step's",
              "`.done.json`, on the 2-core project machine.", "", "## The dives", ""]
    for d in DIVES:
        lines.append(f"- `{d.name}`: `auvpost simulate {' '.join(d.args)}`"
                     + (f" with the config `{yaml.safe_dump({'sim': d.sim}, default_flow_style=True).strip()}`" if d.sim else ""))
    DOC.write_text("\n".join(lines) + "\n")


def main() -> None:
    names = set(sys.argv[1:])
    rows = []
    for d in DIVES:
        if names and d.name not in names:
            continue
        row = run_dive(d)
        rows.append(row)
        print(json.dumps(row), flush=True)
    if not names:
        write_doc(rows)


if __name__ == "__main__":
    main()
