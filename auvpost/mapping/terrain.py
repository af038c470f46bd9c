"""The elevation map gridded from the soundings, the information map I = B * G (ALGORITHMS.md §2) on it, and the
objects found in them; the voxel map's top surface (the ground the planners keep their altitude over)."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numba
import numpy as np
from scipy import ndimage

from auvpost.io.objects import ObjectModel
from auvpost.mapping.config import MapConfig
from auvpost.mapping.rays import RayBatch
from auvpost.mapping.voxels import logodds


@dataclass
class Grid:
    """A north-aligned raster: values[row, col] at x = x0 + (col + 0.5)·res, y = y0 + (row + 0.5)·res."""

    values: np.ndarray
    x0: float
    y0: float
    resolution: float

    def cell_centers(self, rows: np.ndarray, cols: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self.x0 + (cols + 0.5) * self.resolution, self.y0 + (rows + 0.5) * self.resolution


SPACING_BIN = 0.01  # m: the sounding-spacing histograms' bin
SPACING_BINS = 2000  # up to 20 m
GROW = 256  # cells the sounding grid grows by at a time


class SoundingGrid:
    """The soundings (beam returns, world frame) binned per cell as they stream in — count and Σz, mbgrid's
    mean grid — and histograms of their spacing across track (beam to beam in a ping) and along track (ping to
    ping), which set the interpolation radius. Memory follows the surveyed area, not the dive's length."""

    def __init__(self, resolution: float) -> None:
        self.resolution = resolution
        self.col0 = self.row0 = 0  # cell index of array element [0, 0]
        self.count = np.zeros((0, 0), np.int64)
        self.total = np.zeros((0, 0))
        self.across = np.zeros(SPACING_BINS, np.int64)
        self.along = np.zeros(SPACING_BINS, np.int64)
        self._last_centre: np.ndarray | None = None

    def add(self, rays: RayBatch) -> None:
        """The hits of a batch of rays; per ping (rays.scan_starts) the spacing of its returns."""
        across, centres = _ping_spacings(rays.ends, rays.hits, np.asarray(rays.scan_starts, np.int64))
        self._histogram(self.across, across[np.isfinite(across)])
        centres = centres[np.isfinite(centres[:, 0])]
        if len(centres):
            if self._last_centre is not None:
                centres = np.vstack([self._last_centre, centres])
            self._histogram(self.along, np.hypot(*np.diff(centres, axis=0).T))
            self._last_centre = centres[-1]
        points = rays.ends[rays.hits]
        if len(points) == 0:
            return
        cols = np.floor(points[:, 0] / self.resolution).astype(np.int64)
        rows = np.floor(points[:, 1] / self.resolution).astype(np.int64)
        self._cover(cols.min(), cols.max(), rows.min(), rows.max())
        flat = np.ravel_multi_index((rows - self.row0, cols - self.col0), self.count.shape)
        np.add.at(self.count.reshape(-1), flat, 1)  # the batch's cells only, not the whole grid
        np.add.at(self.total.reshape(-1), flat, points[:, 2])

    @staticmethod
    def _histogram(hist: np.ndarray, values: np.ndarray) -> None:
        np.add.at(hist, np.minimum((values / SPACING_BIN).astype(np.int64), SPACING_BINS - 1), 1)

    def _cover(self, c0: int, c1: int, r0: int, r1: int) -> None:
        """Grow the arrays (by GROW cells at a time) to hold cells c0..c1 × r0..r1."""
        rows, cols = self.count.shape
        if rows and r0 >= self.row0 and r1 < self.row0 + rows and c0 >= self.col0 and c1 < self.col0 + cols:
            return
        if not rows:
            self.row0, self.col0 = r0, c0
        new_r0, new_c0 = min(r0, self.row0) - GROW * (r0 < self.row0), min(c0, self.col0) - GROW * (c0 < self.col0)
        new_r1 = max(r1 + 1 + GROW * (r1 >= self.row0 + rows), self.row0 + rows)
        new_c1 = max(c1 + 1 + GROW * (c1 >= self.col0 + cols), self.col0 + cols)
        pad = ((self.row0 - new_r0, new_r1 - self.row0 - rows), (self.col0 - new_c0, new_c1 - self.col0 - cols))
        self.count, self.total = np.pad(self.count, pad), np.pad(self.total, pad)
        self.row0, self.col0 = new_r0, new_c0

    def spacing(self) -> float:
        """The soundings' spacing (m): the larger of the medians across and along track (0 without data)."""
        return max(_histogram_median(self.across), _histogram_median(self.along))


@numba.njit(cache=True, nogil=True)
def _ping_spacings(ends: np.ndarray, hits: np.ndarray, starts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per ping, the 95th percentile of the horizontal gaps between its consecutive returns (the swath's edge, a
    dropped beam; NaN with fewer than two) and the median of their horizontal positions (NaN without returns)."""
    n = starts.shape[0] - 1
    across = np.full(n, np.nan)
    centres = np.full((n, 2), np.nan)
    for s in range(n):
        idx = np.flatnonzero(hits[starts[s]:starts[s + 1]]) + starts[s]
        if idx.shape[0] == 0:
            continue
        x, y = ends[idx, 0], ends[idx, 1]
        if idx.shape[0] > 1:
            across[s] = np.percentile(np.hypot(x[1:] - x[:-1], y[1:] - y[:-1]), 95)
        centres[s, 0], centres[s, 1] = np.median(x), np.median(y)
    return across, centres


def _histogram_median(hist: np.ndarray) -> float:
    n = hist.sum()
    if n == 0:
        return 0.0
    return (int(np.searchsorted(np.cumsum(hist), n / 2)) + 0.5) * SPACING_BIN


COVERAGE_EMPTY, COVERAGE_SOUNDED, COVERAGE_INTERPOLATED = 0, 1, 2


def gridded_elevation(soundings: SoundingGrid, radius: float) -> tuple[Grid, np.ndarray]:
    """(elevation, coverage): the mean height of each cell's soundings; an empty cell within `radius` (m) of
    sounded ones takes their inverse-distance-weighted mean (the beam and ping gaps, a dropped beam), a wider
    hole stays NaN. Coverage per cell: COVERAGE_EMPTY, _SOUNDED or _INTERPOLATED. Cropped to the data."""
    res = soundings.resolution
    count = soundings.count
    if not count.any():
        return Grid(np.full((1, 1), np.nan), 0.0, 0.0, res), np.zeros((1, 1), np.uint8)
    rows, cols = np.nonzero(count)
    crop = (slice(rows.min(), rows.max() + 1), slice(cols.min(), cols.max() + 1))
    count = count[crop]
    sounded = count > 0
    mean = np.where(sounded, soundings.total[crop] / np.maximum(count, 1), 0.0)
    reach = int(np.floor(radius / res))
    values = np.where(sounded, mean, np.nan)
    coverage = sounded.astype(np.uint8) * COVERAGE_SOUNDED
    if reach >= 1:
        dy, dx = np.mgrid[-reach:reach + 1, -reach:reach + 1]
        d = np.hypot(dx, dy)
        kernel = np.where((d > 0) & (d <= radius / res), 1.0 / np.maximum(d, 1.0) ** 2, 0.0)
        # the kernel is symmetric, so OpenCV's correlation is the convolution (zeros beyond the grid)
        weight = cv2.filter2D(sounded.astype(float), -1, kernel, borderType=cv2.BORDER_CONSTANT)
        weighted = cv2.filter2D(mean, -1, kernel, borderType=cv2.BORDER_CONSTANT)
        near = ndimage.distance_transform_edt(~sounded) * res <= radius
        fill = ~sounded & near & (weight > 1e-9)
        values[fill] = weighted[fill] / weight[fill]
        coverage[fill] = COVERAGE_INTERPOLATED
    x0 = float((soundings.col0 + crop[1].start) * res)
    y0 = float((soundings.row0 + crop[0].start) * res)
    return Grid(values, x0, y0, res), coverage


def elevation_map(ijk: np.ndarray, lo: np.ndarray, resolution: float, threshold: float) -> Grid:
    """The voxel map's top: per column, the centre height of the highest voxel with occupancy above threshold
    (NaN where none) — what a vehicle must clear; ijk, lo: the known voxels and their log-odds."""
    ijk = ijk[lo > logodds(threshold)]
    res = resolution
    if len(ijk) == 0:
        return Grid(np.full((1, 1), np.nan), 0.0, 0.0, res)
    i0, j0 = ijk[:, 0].min(), ijk[:, 1].min()
    cols, rows = ijk[:, 0] - i0, ijk[:, 1] - j0
    top = np.full((rows.max() + 1, cols.max() + 1), np.iinfo(np.int64).min, np.int64)
    np.maximum.at(top, (rows, cols), ijk[:, 2])
    values = np.where(top > np.iinfo(np.int64).min, (top + 0.5) * res, np.nan)
    return Grid(values, float(i0 * res), float(j0 * res), res)


def _filled(values: np.ndarray) -> np.ndarray:
    """NaN cells take the value of the nearest valid cell (so edges of the data make no false gradients)."""
    invalid = ~np.isfinite(values)
    if not invalid.any():
        return values
    idx = ndimage.distance_transform_edt(invalid, return_distances=False, return_indices=True)
    return values[tuple(idx)]


def information_map(elevation: Grid, sigma_m: float) -> Grid:
    """I = B * G: Sobel gradient magnitude of the elevation (m/m), smoothed by a Gaussian of σ = nav σ."""
    e = _filled(elevation.values)
    scale = 8.0 * elevation.resolution  # the Sobel kernels sum |w| = 8 over a two-cell baseline
    gx = ndimage.sobel(e, axis=1) / scale
    gy = ndimage.sobel(e, axis=0) / scale
    g = np.hypot(gx, gy)
    info = ndimage.gaussian_filter(g, sigma=max(sigma_m / elevation.resolution, 0.5))
    info[~np.isfinite(elevation.values)] = np.nan
    return Grid(info, elevation.x0, elevation.y0, elevation.resolution)


@dataclass
class Detection:
    id: str
    centroid: np.ndarray  # world, m
    bbox_min: np.ndarray
    bbox_max: np.ndarray
    height: float  # m above the surrounding seabed
    area: float  # m² footprint
    score: float  # peak information
    pixel_box: tuple[int, int, int, int]  # col0, row0, col1, row1 in the grids
    matched_object: str | None = None
    match_distance: float | None = None

    def as_dict(self) -> dict:
        return {
            "id": self.id, "centroid": self.centroid.round(3).tolist(), "bbox_min": self.bbox_min.round(3).tolist(),
            "bbox_max": self.bbox_max.round(3).tolist(), "height": round(self.height, 3), "area": round(self.area, 2),
            "score": round(self.score, 4), "matched_object": self.matched_object,
            "match_distance": None if self.match_distance is None else round(self.match_distance, 3),
        }


def detect_objects(elevation: Grid, info: Grid, config: MapConfig) -> list[Detection]:
    """Objects: high-information regions (hysteresis: seeds above median + k·σ, grown above median + k/2·σ,
    σ the robust spread of the map), filled, kept where they stand above the surrounding seabed."""
    res = elevation.resolution
    valid = np.isfinite(info.values)
    if valid.sum() < 10:
        return []
    vals = info.values[valid]
    med = np.median(vals)
    spread = max(1.4826 * np.median(np.abs(vals - med)), 1e-6)
    seeds = valid & (info.values > med + config.detection_k * spread)
    grown = valid & (info.values > med + 0.5 * config.detection_k * spread)
    labels, _ = ndimage.label(grown)
    keep = np.unique(labels[seeds])
    candidate = np.isin(labels, keep[keep > 0])
    candidate = ndimage.binary_fill_holes(ndimage.binary_closing(candidate, iterations=max(1, int(round(0.5 / res)))))
    e = _filled(elevation.values)
    ring_cells = max(2, int(round(1.0 / res)))
    parts, _ = ndimage.label(candidate, structure=np.ones((3, 3)))
    out: list[Detection] = []
    for k, region in enumerate(ndimage.find_objects(parts), start=1):
        pad = tuple(slice(max(0, s.start - ring_cells - 1), s.stop + ring_cells + 1) for s in region)
        mask = parts[pad] == k
        ring = ndimage.binary_dilation(mask, iterations=ring_cells) & ~candidate[pad] & valid[pad]
        if ring.sum() < 5:
            continue
        ground = float(np.median(e[pad][ring]))
        top = float(e[pad][mask].max())
        height = top - ground
        # the region is the object's outline blurred by the information map's Gaussian, and by whatever blurs the
        # elevation (an imaging sonar's returns): its extent is trimmed to the cells that stand above the seabed,
        # its centre is that of their volume above it (the fringe, barely raised, weighs little)
        raised = mask & (e[pad] > ground + config.min_object_height / 2)
        area = float(raised.sum()) * res * res
        if area < config.min_object_area or height < config.min_object_height:
            continue
        r_rows, r_cols = np.nonzero(raised)
        rx, ry = elevation.cell_centers(r_rows + pad[0].start, r_cols + pad[1].start)
        volume = e[pad][raised] - ground
        out.append(Detection(
            id=f"det_{len(out) + 1}",
            centroid=np.array([np.average(rx, weights=volume), np.average(ry, weights=volume), ground + height / 2]),
            bbox_min=np.array([rx.min() - res / 2, ry.min() - res / 2, ground]),
            bbox_max=np.array([rx.max() + res / 2, ry.max() + res / 2, top]),
            height=height, area=area, score=float(np.nanmax(info.values[pad][mask])),
            pixel_box=(int(r_cols.min() + pad[1].start), int(r_rows.min() + pad[0].start),
                       int(r_cols.max() + pad[1].start), int(r_rows.max() + pad[0].start)),
        ))
    return out


def match_detections(detections: list[Detection], objects: list[ObjectModel]) -> None:
    """Pair detections with a-priori objects, nearest first, within 3 σ of the a-priori position plus half the
    detection's size; each object is matched at most once."""
    pairs = []
    for d in detections:
        half = 0.5 * float(np.max(d.bbox_max[:2] - d.bbox_min[:2]))
        for o in objects:
            dist = float(np.linalg.norm(d.centroid[:2] - o.position[:2]))
            if dist <= 3 * o.position_sigma + half:
                pairs.append((dist, d, o))
    used: set[str] = set()
    for dist, d, o in sorted(pairs, key=lambda p: p[0]):
        if d.matched_object is None and o.id not in used:
            d.matched_object, d.match_distance = o.id, dist
            used.add(o.id)
