"""The mission file a plan produces (docs/mission.md): a sequence of mission elements as in the paper (fig. 1, 11) —
planned motion, the object (its id in objects.yaml or its coordinates) and the action — plus GeoJSON of the tracks."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum
from pathlib import Path

import numpy as np
import yaml

from auvpost.errors import read_yaml
from auvpost.io.workspace import dumps, write_text
from auvpost.planning.errors import PlanningError

FORMAT = "auvpost-mission-1"


class Motion(StrEnum):
    TRANSIT = "transit"  # getting somewhere: turns, legs between objects
    TRACK = "track"  # a survey line
    PHOTO_PASS = "photo_pass"  # a pass over an object with the camera
    VIEW = "view"  # move to a viewpoint and scan from it


class Action(StrEnum):
    NONE = "none"
    MBES_SURVEY = "mbes_survey"  # log the multibeam
    SURVEY_PHOTOGRAPHY = "survey_photography"  # photograph everything along the motion
    TARGET_PHOTOGRAPHY = "target_photography"  # reference at the CP set, then photograph the given targets
    SCAN = "scan"  # a 3D scan from the end of the motion


@dataclass
class MissionElement:
    motion: Motion
    path: np.ndarray  # (N, 3) world x, y, z (m) of the planned motion, ≤ plan.sample_spacing apart
    action: Action = Action.NONE
    object: str | None = None  # id in objects.yaml
    object_position: list[float] | None = None  # world coordinates when the object has no id
    cp_set: str | None = None  # the CP set to reference at
    fallback_cp_sets: list[str] = field(default_factory=list)  # tried in order when cp_set is not recognised
    targets: list[str] = field(default_factory=list)
    view_direction: list[float] | None = None  # unit vector the scanner / camera looks along at the end (VIEW)

    @property
    def length(self) -> float:
        return float(np.linalg.norm(np.diff(self.path, axis=0), axis=1).sum()) if len(self.path) > 1 else 0.0

    def as_dict(self, index: int) -> dict:
        out: dict = {"id": f"e{index + 1}", "motion": self.motion.value, "action": self.action.value,
                     "length_m": round(self.length, 2)}
        for key in ("object", "object_position", "cp_set", "view_direction"):
            if getattr(self, key) is not None:
                out[key] = getattr(self, key)
        if self.fallback_cp_sets:
            out["fallback_cp_sets"] = self.fallback_cp_sets
        if self.targets:
            out["targets"] = self.targets
        out["path"] = np.round(self.path, 3).tolist()
        return out


@dataclass
class Mission:
    kind: str  # survey, photo, scan, tour
    frame: str
    elements: list[MissionElement]
    speed: float  # m/s, for the duration
    georef: object = None  # the frame's place on the Earth (io.geo.LocalGrid), where the map was placed

    def _projected(self, path: np.ndarray) -> np.ndarray:
        return np.column_stack([path[:, :2] + self.georef.origin, path[:, 2]])

    def _lonlat(self, path: np.ndarray) -> np.ndarray:
        lon, lat = self.georef.to_geographic(path[:, 0] + self.georef.origin[0], path[:, 1] + self.georef.origin[1])
        return np.column_stack([lon, lat, path[:, 2]])

    def path(self) -> np.ndarray:
        """The whole planned motion, elements joined."""
        parts = [e.path for e in self.elements if len(e.path)]
        return np.concatenate(parts) if parts else np.zeros((0, 3))

    @property
    def length(self) -> float:
        return float(sum(e.length for e in self.elements))

    def as_dict(self) -> dict:
        """The mission file: paths in the local frame and, where it is placed, in its projected CRS (easting,
        northing, z) and geographic (lon, lat in WGS 84, z)."""
        out = {"format": FORMAT, "kind": self.kind, "frame": self.frame, "speed": self.speed,
               "length_m": round(self.length, 2), "duration_s": round(self.length / self.speed, 1)}
        elements = [e.as_dict(i) for i, e in enumerate(self.elements)]
        if self.georef is not None:
            out["georef"] = self.georef.as_dict()
            for element, e in zip(elements, self.elements):
                element["path_projected"] = np.round(self._projected(e.path), 3).tolist()
                element["path_lonlat"] = [[round(float(a), 8), round(float(b), 8), round(float(c), 3)]
                                          for a, b, c in self._lonlat(e.path)]
        out["elements"] = elements
        return out

    def geojson(self) -> dict:
        """One LineString feature per element: RFC 7946 (lon, lat in WGS 84, z) where the frame is placed on the
        Earth, else [x, y, z] in the local frame (named in a `crs` member, which RFC 7946 has not)."""
        feats = []
        for i, e in enumerate(self.elements):
            props = {k: v for k, v in e.as_dict(i).items() if k != "path"}
            coords = (np.round(e.path, 3).tolist() if self.georef is None else
                      [[round(float(a), 8), round(float(b), 8), round(float(c), 3)] for a, b, c in self._lonlat(e.path)])
            feats.append({"type": "Feature", "properties": props, "geometry": {"type": "LineString", "coordinates": coords}})
        if self.georef is not None:
            return {"type": "FeatureCollection", "features": feats}
        return {"type": "FeatureCollection", "crs": {"type": "name", "properties": {"name": f"local ENU frame '{self.frame}'"}},
                "features": feats}


def write_mission(folder: Path, mission: Mission) -> None:
    """mission.yaml and tracks.geojson in folder (each written atomically)."""
    write_text(folder / "mission.yaml", yaml.safe_dump(mission.as_dict(), sort_keys=False, default_flow_style=None, width=200))
    write_text(folder / "tracks.geojson", dumps(mission.geojson()))


def load_mission(path: Path) -> Mission:
    """Read a mission file back (for `plan check`), validating what the validator relies on."""
    path = Path(path)
    hint = "see docs/mission.md for the mission format"
    data = read_yaml(path, what="mission file", error=PlanningError, hint=hint)
    if not isinstance(data, dict) or data.get("format") != FORMAT or not isinstance(data.get("elements"), list):
        raise PlanningError(f"{path} is not an auvpost mission ({FORMAT} with an 'elements' list)", hint=hint)
    elements = []
    for i, item in enumerate(data["elements"]):
        try:
            pts = np.asarray(item["path"], float).reshape(-1, 3)
            if not np.all(np.isfinite(pts)):
                raise ValueError("non-finite coordinates")
            elements.append(MissionElement(
                motion=Motion(item["motion"]), path=pts, action=Action(item.get("action", "none")),
                object=item.get("object"), object_position=item.get("object_position"), cp_set=item.get("cp_set"),
                fallback_cp_sets=list(item.get("fallback_cp_sets", [])), targets=list(item.get("targets", [])),
                view_direction=item.get("view_direction")))
        except (KeyError, TypeError, ValueError) as err:
            raise PlanningError(f"{path}: elements[{i}] is invalid ({err})", hint=hint) from None
    speed = data.get("speed", 1.0)
    if isinstance(speed, bool) or not isinstance(speed, (int, float)) or not 0 < speed < float("inf"):
        raise PlanningError(f"{path}: speed must be a positive number of m/s, got {speed!r}", hint=hint)
    return Mission(kind=str(data.get("kind", "")), frame=str(data.get("frame", "map")), elements=elements,
                   speed=float(speed))
