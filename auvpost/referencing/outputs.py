"""The files `reference` writes: frames.csv, and the refined object file of --refine-model."""

from __future__ import annotations

import csv
import io
from pathlib import Path


from auvpost.errors import read_yaml
from auvpost.io.workspace import write_text
from auvpost.referencing.audit import FRAME_FIELDS
from auvpost.referencing.errors import ReferencingError

def write_refined_model(objects: Path, out: Path, rates: dict[str, dict[str, float | None]], min_rate: float) -> None:
    """The object file with only the CPs identified in at least min_rate of the frames that had them in view
    (paper §3.3); a set left with fewer than 3 keeps its 3 most reliable CPs."""
    import yaml

    data = read_yaml(objects, what="object file", error=ReferencingError)
    for obj in data["objects"]:
        for cps in obj.get("cp_sets") or []:
            rate = rates.get(f"{obj['id']}/{cps['id']}", {})
            score = {n: rate.get(str(int(n))) or 0.0 for n in cps["points"]}
            keep = [n for n in cps["points"] if score[n] >= min_rate]
            if len(keep) < 3:
                keep = sorted(cps["points"], key=lambda n: -score[n])[:3]
            cps["points"] = {n: cps["points"][n] for n in cps["points"] if n in keep}
            cps["detection_rate"] = {n: score[n] for n in cps["points"]}
    write_text(out, yaml.safe_dump(data, sort_keys=False))


def write_frames(path: Path, rows: list[dict]) -> None:
    """frames.csv: a row per stereo pair, the columns FRAME_FIELDS (docs/reference.md)."""
    buf = io.StringIO()
    writer = csv.DictWriter(buf, FRAME_FIELDS, extrasaction="ignore")
    writer.writeheader()
    writer.writerows(rows)
    write_text(path, buf.getvalue())
