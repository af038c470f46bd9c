"""The object database (objects.yaml): a-priori objects with their characteristic-point (CP) sets and targets.

Poses are object → world (ENU, the log's world frame): a point p_obj of the object's frame sits at
R(orientation) · p_obj + position. See docs/objects.md for the format, field by field.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from auvpost.errors import read_yaml
from auvpost.geometry import quat_to_matrix
from auvpost.io.errors import IngestError


@dataclass(frozen=True)
class Target:
    id: str
    position: np.ndarray  # object frame, m
    cp_set: str


@dataclass(frozen=True)
class ObjectModel:
    id: str
    type: str
    position: np.ndarray  # a-priori, world, m
    orientation: np.ndarray  # x, y, z, w, object → world
    position_sigma: float  # m, horizontal 1-σ of the a-priori position
    depth_sigma: float  # m, vertical 1-σ
    yaw_sigma_deg: float  # 1-σ of the a-priori heading
    cp_sets: dict[str, dict[int, np.ndarray]]  # set id → CP number → object-frame point, m
    targets: list[Target] = field(default_factory=list)
    mesh: str | None = None

    def to_world(self, pts: np.ndarray) -> np.ndarray:
        return np.asarray(pts, float) @ quat_to_matrix(self.orientation).T + self.position


def _vector(value: object, n: int, where: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float) if isinstance(value, (list, tuple)) else None
    except (TypeError, ValueError):
        arr = None
    if arr is None or arr.shape != (n,) or not np.all(np.isfinite(arr)):
        raise IngestError(f"{where}: expected a list of {n} finite numbers, got {value!r}",
                          hint="see docs/objects.md for the object file format")
    return arr


def _number(item: dict, key: str, default: float, where: str, *, positive: bool = True) -> float:
    value = item.get(key, default)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value) or (positive and value <= 0):
        raise IngestError(f"{where}.{key}: expected a {'positive ' if positive else ''}number, got {value!r}",
                          hint="see docs/objects.md for the object file format")
    return float(value)


def _cp_number(value: object, where: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise IngestError(f"{where}: CP numbers are integers, got {value!r}", hint="see docs/objects.md for the format")
    return value


def load_objects(path: Path) -> list[ObjectModel]:
    """Read and validate an object database; any problem is one IngestError naming the field."""
    path = Path(path)
    data = read_yaml(path, what="object file", error=IngestError, hint="see docs/objects.md for the format")
    if not isinstance(data, dict) or not isinstance(data.get("objects"), list):
        raise IngestError(f"object file {path} has no 'objects' list", hint="see docs/objects.md for the format")
    models, seen = [], set()
    for i, item in enumerate(data["objects"]):
        where = f"{path.name}: objects[{i}]"
        if not isinstance(item, dict) or "id" not in item:
            raise IngestError(f"{where} has no 'id'", hint="see docs/objects.md for the format")
        oid = str(item["id"])
        if oid in seen:
            raise IngestError(f"{where}: duplicate object id '{oid}'")
        seen.add(oid)
        where = f"{path.name}: object '{oid}'"
        q = _vector(item.get("orientation", [0, 0, 0, 1]), 4, f"{where}.orientation")
        if abs(np.linalg.norm(q) - 1.0) > 1e-3:
            raise IngestError(f"{where}.orientation is not a unit quaternion (norm {np.linalg.norm(q):.4f})")
        for key in ("cp_sets", "targets"):
            if not isinstance(item.get(key) or [], list):
                raise IngestError(f"{where}.{key}: expected a list, got {item[key]!r}", hint="see docs/objects.md for the format")
        cp_sets: dict[str, dict[int, np.ndarray]] = {}
        for j, cps in enumerate(item.get("cp_sets") or []):
            if not isinstance(cps, dict) or not isinstance(cps.get("points"), dict) or "id" not in cps:
                raise IngestError(f"{where}.cp_sets[{j}] needs 'id' and a 'points' mapping")
            pts = {_cp_number(n, f"{where}.cp_sets[{cps['id']}].points"): _vector(p, 3, f"{where}.cp_sets[{cps['id']}].points[{n}]")
                   for n, p in cps["points"].items()}
            if len(pts) < 3:
                raise IngestError(f"{where}.cp_sets[{cps['id']}] has {len(pts)} points; referencing needs at least 3")
            cp_sets[str(cps["id"])] = pts
        targets = []
        for j, t in enumerate(item.get("targets") or []):
            if not isinstance(t, dict) or "id" not in t:
                raise IngestError(f"{where}.targets[{j}] has no 'id'")
            cp = str(t.get("cp_set", next(iter(cp_sets), "")))
            if cp_sets and cp not in cp_sets:
                raise IngestError(f"{where}.targets[{t['id']}] links to unknown CP set '{cp}'")
            targets.append(Target(str(t["id"]), _vector(t.get("position"), 3, f"{where}.targets[{t['id']}].position"), cp))
        models.append(ObjectModel(
            id=oid, type=str(item.get("type", "object")), position=_vector(item.get("position"), 3, f"{where}.position"),
            orientation=q / np.linalg.norm(q), position_sigma=_number(item, "position_sigma", 1.0, where),
            depth_sigma=_number(item, "depth_sigma", 0.5, where), yaw_sigma_deg=_number(item, "yaw_sigma_deg", 5.0, where),
            cp_sets=cp_sets, targets=targets, mesh=item.get("mesh"),
        ))
    return models


DETECTED = "detected"  # every object the map found


def object_box(object_id: str, *, objects: Path | None, detections: Path) -> tuple[np.ndarray, np.ndarray]:
    """An object's box (world): its map detection (WS/map/detections.json) when there is one, else its objects.yaml
    CPs and origin; for DETECTED, the box around every detection of the map."""
    import json

    found = json.loads(detections.read_text())["detections"] if detections.exists() else []
    if object_id == DETECTED:
        if not found:
            raise IngestError(f"`object: {DETECTED}` needs the map's detections, and {detections} has none",
                              hint="run the map step first, or name the object")
        return np.min([d["bbox_min"] for d in found], axis=0), np.max([d["bbox_max"] for d in found], axis=0)
    for d in found:
        if object_id in (d["matched_object"], d["id"]):
            return np.array(d["bbox_min"]), np.array(d["bbox_max"])
    for obj in load_objects(objects) if objects is not None else []:
        if obj.id == object_id:
            pts = obj.to_world(np.array([p for s in obj.cp_sets.values() for p in s.values()]))
            return np.minimum(pts.min(0), obj.position), np.maximum(pts.max(0), obj.position)
    raise IngestError(f"object '{object_id}' is neither in {detections} nor in the object file",
                      hint="map the dive first or give --objects objects.yaml")
