"""What the planners and the validator know of the world: the occupied voxels of the dive's map (clearance), the
elevation map (altitude) and the forbidden zones."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import tifffile
import yaml
from scipy.spatial import cKDTree
from shapely import contains_xy
from shapely.geometry import Polygon

from auvpost.config import overlay
from auvpost.errors import ConfigError, read_yaml
from auvpost.io.workspace import Workspace
from auvpost.mapping.config import MapConfig
from auvpost.mapping.errors import MappingError
from auvpost.mapping.store import load_map
from auvpost.mapping.terrain import Grid, elevation_map
from auvpost.mapping.voxels import VoxelMap, logodds
from auvpost.planning.errors import PlanningError

def workspace_map_config(workspace: Workspace) -> MapConfig:
    """The map section the workspace's map was made with (WS/map/config.yaml): its occupancy and elevation
    thresholds are what the planners must read the map with."""
    path = workspace.step_dir("map") / "config.yaml"
    if not path.exists():
        return MapConfig()
    data = read_yaml(path, what="map configuration", error=PlanningError, hint="rebuild the map with `auvpost map --force`")
    try:
        return overlay(MapConfig(), (data or {}).get("map", {}), str(path))
    except (ConfigError, AttributeError) as err:
        raise PlanningError(f"map configuration {path} is invalid: {err}", hint="rebuild the map with `auvpost map --force`") from None


def workspace_georef(workspace: Workspace):
    """Where the workspace's map lies on the Earth (a LocalGrid, from WS/map/summary.json), None if not placed."""
    from auvpost.io.geo import LocalGrid

    path = workspace.step_dir("map") / "summary.json"
    georef = json.loads(path.read_text()).get("georef") if path.exists() else None
    return None if georef is None else LocalGrid(georef["origin_lon"], georef["origin_lat"], crs=georef["crs"])


def workspace_map(workspace: Workspace) -> tuple[VoxelMap, str]:
    """(voxel map, frame) of a workspace's map step, or a PlanningError saying how to make one."""
    path = workspace.step_dir("map") / "voxels.npz"
    if not path.exists():
        raise PlanningError(f"{workspace.root} has no map ({path} is missing)", hint="run `auvpost map DIVE --out WS` first")
    try:
        return load_map(path)
    except MappingError as err:
        raise PlanningError(str(err), hint=err.hint) from None


def workspace_information(workspace: Workspace) -> Grid:
    """The map step's information map (WS/map/information.tif, on the gridded elevation), placed by its summary."""
    folder = workspace.step_dir("map")
    try:
        g = json.loads((folder / "summary.json").read_text())["elevation_grid"]
        values = tifffile.imread(folder / "information.tif")[::-1].astype(float)  # files are north-up
    except (OSError, KeyError, ValueError) as err:
        raise PlanningError(f"cannot read the information map of {workspace.root}: {err}",
                            hint="rebuild the map with `auvpost map --force`") from None
    return Grid(values, g["x0"], g["y0"], g["resolution"])


@dataclass
class Environment:
    frame: str
    resolution: float
    occupied: np.ndarray  # (N, 3) centres of the occupied voxels, world m
    ground: Grid | None  # elevation map: the top of the seabed and structures per column
    forbidden: list[Polygon] = field(default_factory=list)
    voxels: VoxelMap | None = None
    _tree: cKDTree | None = None

    @classmethod
    def from_map(cls, vm: VoxelMap, frame: str, forbidden: list[Polygon] | None = None, *,
                 thresholds: MapConfig | None = None) -> Environment:
        """Obstacles above the map's occupied threshold, the ground at its elevation threshold τ (ALGORITHMS.md §2)."""
        thresholds = thresholds or MapConfig()
        ijk, lo = vm.known_voxels()
        occ = vm.centers(ijk[lo > logodds(thresholds.occupied_threshold)])
        ground = elevation_map(ijk, lo, vm.resolution, thresholds.elevation_threshold) if len(ijk) else None
        return cls(frame, vm.resolution, occ, ground, list(forbidden or []), vm)

    @classmethod
    def from_workspace(cls, workspace: Workspace, forbidden: list[Polygon] | None = None) -> Environment:
        return cls.from_map(*workspace_map(workspace), forbidden, thresholds=workspace_map_config(workspace))

    @classmethod
    def empty(cls, forbidden: list[Polygon] | None = None) -> Environment:
        """No map: only the forbidden zones, depth and turn radius can be checked."""
        return cls("map", 0.1, np.zeros((0, 3)), None, list(forbidden or []))

    @property
    def tree(self) -> cKDTree | None:
        if self._tree is None and len(self.occupied):
            self._tree = cKDTree(self.occupied)
        return self._tree

    def clearance(self, pts: np.ndarray) -> np.ndarray:
        """Distance (m) from each point to the nearest occupied voxel's surface (conservative: to its centre less
        half its diagonal); +inf where the map has no occupied voxel."""
        pts = np.asarray(pts, float).reshape(-1, 3)
        if self.tree is None:
            return np.full(len(pts), np.inf)
        d, _ = self.tree.query(pts, k=1)
        return np.maximum(d - self.resolution * np.sqrt(3) / 2, 0.0)

    def ground_height(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Top of the seabed / structures at (x, y) (max over the 3 × 3 cells around, for safety); NaN where the
        map has no data."""
        x, y = np.asarray(x, float), np.asarray(y, float)
        g = self.ground
        if g is None:
            return np.full(x.shape, np.nan)
        col = np.floor((x - g.x0) / g.resolution).astype(np.int64)
        row = np.floor((y - g.y0) / g.resolution).astype(np.int64)
        h, w = g.values.shape
        best = np.full(x.shape, np.nan)
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                r, c = row + dr, col + dc
                inside = (r >= 0) & (r < h) & (c >= 0) & (c < w)
                v = np.full(x.shape, np.nan)
                v[inside] = g.values[r[inside], c[inside]]
                best = np.fmax(best, v)
        return best

    def _ground_in(self, polygon: Polygon) -> np.ndarray:
        g = self.ground
        if g is None:
            return np.zeros(0)
        rows, cols = np.nonzero(np.isfinite(g.values))
        x, y = g.cell_centers(rows, cols)
        inside = contains_xy(polygon, x, y)
        return g.values[rows[inside], cols[inside]]

    def ground_level(self, polygon: Polygon) -> float:
        """Median seabed height over a polygon (for a survey depth); NaN without map data there."""
        v = self._ground_in(polygon)
        return float(np.median(v)) if len(v) else float("nan")

    def ground_top(self, polygon: Polygon) -> float:
        """Highest mapped point (seabed or structure) over a polygon; NaN without map data there."""
        v = self._ground_in(polygon)
        return float(v.max()) if len(v) else float("nan")


def load_polygon(text: str, what: str) -> Polygon:
    """A polygon from 'x1,y1 x2,y2 …' (at least 3 vertices) or a path to a GeoJSON/YAML file with the same list."""
    path = Path(text)
    try:
        if path.exists():
            data = yaml.safe_load(path.read_text())
            if isinstance(data, dict) and "coordinates" in data:
                data = data["coordinates"][0] if data.get("type") == "Polygon" else data["coordinates"]
            pts = [(float(p[0]), float(p[1])) for p in data]
        else:
            pts = [tuple(float(v) for v in pair.split(",")) for pair in text.split()]
        poly = Polygon(pts) if len(pts) >= 3 else None
    except (ValueError, TypeError, IndexError, OSError) as err:
        raise PlanningError(f"{what}: cannot read a polygon from {text!r} ({err})",
                            hint="give 'x1,y1 x2,y2 x3,y3 …' in the map frame (m), or a file with that list") from None
    if poly is None or not poly.is_valid or poly.area <= 0:
        raise PlanningError(f"{what}: {text!r} is not a valid polygon (3+ vertices, not self-intersecting)",
                            hint="give 'x1,y1 x2,y2 x3,y3 …' in the map frame (m)")
    return poly
