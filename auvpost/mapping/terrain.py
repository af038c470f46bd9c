"""From the voxel map: the elevation map, the information map I = B * G (ALGORITHMS.md §2), and the objects."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from auvpost.io.objects import ObjectModel
from auvpost.mapping.config import MapConfig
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


def elevation_map(ijk: np.ndarray, lo: np.ndarray, resolution: float, threshold: float) -> Grid:
    """Per column, the centre height of the highest voxel with occupancy above threshold (NaN where none);
    ijk, lo: the known voxels and their log-odds."""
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
        # the region is the object's outline blurred by the information map's Gaussian: its centroid is
        # unbiased, its extent is trimmed to the cells that stand above the seabed
        raised = mask & (e[pad] > ground + config.min_object_height / 2)
        area = float(raised.sum()) * res * res
        if area < config.min_object_area or height < config.min_object_height:
            continue
        rows, cols = np.nonzero(mask)
        x, y = elevation.cell_centers(rows + pad[0].start, cols + pad[1].start)
        r_rows, r_cols = np.nonzero(raised)
        rx, ry = elevation.cell_centers(r_rows + pad[0].start, r_cols + pad[1].start)
        out.append(Detection(
            id=f"det_{len(out) + 1}",
            centroid=np.array([x.mean(), y.mean(), ground + height / 2]),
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
