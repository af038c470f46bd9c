"""Side-scan contacts against the simulator's truth, over the scenes and seeds (issue 27's bar).

    .venv/bin/python benchmarks/accuracy_sidescan.py [SCENE:SEED ...]

Each dive is simulated with its survey legs only and the side-scan (`simulate --no-photo --sidescan`), then
`auvpost sidescan` runs on its XTF, both as a user runs them (fresh processes). Per object: the distance from its
nearest contact to its true centre and that contact's height against the true one; per dive: the contacts that
match no object, and the seabed the mosaic covers. The defaults were tuned on the seeds TUNED names; the others
are held out. Prints a Markdown table (docs/sidescan.md).
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

AUVPOST = str(Path(sys.executable).with_name("auvpost"))
DIVES = ["flat:0", "flat:1", "flat:2", "flat:3", "flat:4", "manifold:0", "manifold:1", "manifold:2",
         "breakwater:0", "breakwater:1", "breakwater:2"]
TUNED = {"flat": {0, 1, 2}, "manifold": {0, 1}, "breakwater": {0, 1}}  # the seeds the defaults were tuned on


def score(scene: str, seed: int, root: Path) -> list[str]:
    """The table's rows for one dive."""
    dive, ws = root / f"{scene}{seed}", root / f"{scene}{seed}_ws"
    subprocess.run([AUVPOST, "-q", "simulate", "--scene", scene, "--seed", str(seed), "--out", str(dive),
                    "--no-photo", "--sidescan"], check=True, capture_output=True)
    subprocess.run([AUVPOST, "-q", "sidescan", str(dive / "sidescan.xtf"), "--out", str(ws)], check=True,
                   capture_output=True)
    geo = json.loads((dive / "truth" / "georef.json").read_text())
    contacts = json.loads((ws / "sidescan" / "contacts.json").read_text())
    mosaic = json.loads((ws / "sidescan" / "summary.json").read_text())["mosaic"]
    xy = np.array([[c["x"] - geo["origin_easting"], c["y"] - geo["origin_northing"]] for c in contacts]).reshape(-1, 2)
    rows, matched = [], set()
    for obj in json.loads((dive / "truth" / "objects.json").read_text())["objects"]:
        true_height = obj["bbox_max"][2] - obj["bbox_min"][2]
        if not len(xy):
            rows.append([f"{scene} {seed}", obj["id"], "none", "", ""])
            continue
        d = np.hypot(*(xy - np.array(obj["centroid"][:2])).T)
        k = int(np.argmin(d))
        matched.add(k)
        c = contacts[k]
        rows.append([f"{scene} {seed}{'' if seed in TUNED[scene] else ' (held out)'}", obj["id"], f"{d[k]:.2f} m",
                     f"{c['height']:.2f} / {true_height:.2f} m ({c['height'] / true_height - 1:+.0%})", str(c["looks"])])
    area = mosaic["cells_filled"] * mosaic["resolution"] ** 2
    others = [""] * (len(rows) - 1) + [f"{len(contacts) - len(matched)} in {area / 10_000:.1f} ha"]
    return ["| " + " | ".join([*row, other]) + " |" for row, other in zip(rows, others)]


def main(argv: list[str]) -> None:
    dives = [(d.split(":")[0], int(d.split(":")[1])) for d in (argv or DIVES)]
    print("| dive | object | contact – true centre | height / true | looks | other contacts |")
    print("| --- | --- | --- | --- | --- | --- |")
    with tempfile.TemporaryDirectory() as tmp:
        for scene, seed in dives:
            for row in score(scene, seed, Path(tmp)):
                print(row, flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
