"""File exports in the formats users of this field expect: PLY points, GeoTIFF grids, PNG previews, OctoMap .bt."""

from __future__ import annotations

from pathlib import Path

import cv2
import numba
import numpy as np

from auvpost.io.workspace import atomic_path


def write_ply_points(path: Path, xyz: np.ndarray, fields: dict[str, np.ndarray] | None = None) -> None:
    """Binary little-endian PLY of points with float32 x, y, z and extra float32 scalar fields."""
    fields = fields or {}
    names = ["x", "y", "z", *fields]
    data = np.empty(len(xyz), dtype=[(n, "<f4") for n in names])
    data["x"], data["y"], data["z"] = np.asarray(xyz).T
    for n, v in fields.items():
        data[n] = v
    header = "ply\nformat binary_little_endian 1.0\n" + f"element vertex {len(xyz)}\n"
    header += "".join(f"property float {n}\n" for n in names) + "end_header\n"
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        fh.write(header.encode())
        fh.write(data.tobytes())


def write_geotiff(path: Path, grid: np.ndarray, *, x0: float, y0: float, resolution: float, description: str,
                  frame: str = "", crs=None, origin: tuple[float, float] = (0.0, 0.0)) -> None:
    """Float32 GeoTIFF (north up, NaN no data, deflate, with overviews) of a grid whose row 0 is the southern edge
    (y0) and column 0 the western (x0), written by rasterio (GDAL) so that QGIS and GDAL read it as it is.

    With a crs (pyproj), x0 and y0 are relative to origin (a local grid's, in that CRS) and the file is placed in
    the CRS with its EPSG code; without, the grid stays in the local frame, named in the file's tags."""
    import rasterio
    from affine import Affine
    from rasterio.enums import Resampling

    values = np.ascontiguousarray(grid[::-1].astype(np.float32))
    rows, cols = values.shape
    transform = Affine(resolution, 0.0, origin[0] + x0, 0.0, -resolution, origin[1] + y0 + rows * resolution)  # north up
    tiled = rows >= 16 and cols >= 16
    with atomic_path(path) as tmp:
        with rasterio.open(tmp, "w", driver="GTiff", height=rows, width=cols, count=1, dtype="float32",
                           crs=crs.to_wkt() if crs is not None else None,
                           nodata=float("nan"), compress="deflate", transform=transform, tiled=tiled,
                           **({"blockxsize": 256, "blockysize": 256} if tiled and rows >= 256 and cols >= 256 else {})) as ds:
            ds.write(values, 1)
            ds.set_band_description(1, description)
            ds.update_tags(frame=frame if crs is None else crs.to_string(), units="m")
            levels = [f for f in (2, 4, 8, 16) if min(rows, cols) // f >= 8]
            if levels:
                ds.build_overviews(levels, Resampling.average)
                ds.update_tags(ns="rio_overview", resampling="average")


def hillshade(z: np.ndarray, resolution: float, *, azimuth_deg: float = 315.0, altitude_deg: float = 45.0) -> np.ndarray:
    """Lambertian shading in [0, 1] of a height grid (row 0 south) lit from the azimuth (clockwise from north)
    and altitude GDAL's gdaldem uses by default; NaN where z is."""
    filled = np.where(np.isfinite(z), z, np.nanmedian(z) if np.isfinite(z).any() else 0.0)
    # a grid one cell wide (a single sonar line) has no slope across it
    dz_dy = np.gradient(filled, resolution, axis=0) if z.shape[0] > 1 else np.zeros_like(filled)
    dz_dx = np.gradient(filled, resolution, axis=1) if z.shape[1] > 1 else np.zeros_like(filled)
    az, alt = np.radians(azimuth_deg), np.radians(altitude_deg)
    light = np.array([np.sin(az) * np.cos(alt), np.cos(az) * np.cos(alt), np.sin(alt)])  # east, north, up
    normal_len = np.sqrt(dz_dx ** 2 + dz_dy ** 2 + 1.0)
    shade = (-dz_dx * light[0] - dz_dy * light[1] + light[2]) / normal_len
    return np.where(np.isfinite(z), np.clip(shade, 0.0, 1.0), np.nan)


def write_png_preview(path: Path, grid: np.ndarray, *, boxes: list[tuple[int, int, int, int]] = (),
                      labels: list[str] = (), shade: np.ndarray | None = None) -> None:
    """Colour-mapped PNG of a grid (north up), no-data black, with boxes (col0, row0, col1, row1; row 0 south);
    with a hillshade (hillshade()), the colours are modulated by it, as a shaded relief."""
    valid = np.isfinite(grid)
    lo, hi = (np.percentile(grid[valid], [1, 99]) if valid.any() else (0.0, 1.0))
    scaled = np.zeros(grid.shape, np.uint8)
    scaled[valid] = np.clip((grid[valid] - lo) / max(hi - lo, 1e-9) * 255, 0, 255).astype(np.uint8)
    img = cv2.applyColorMap(scaled, cv2.COLORMAP_VIRIDIS)
    if shade is not None:
        img = (img * (0.35 + 0.65 * np.nan_to_num(shade))[..., None]).astype(np.uint8)
    img[~valid] = 0
    rows = grid.shape[0]
    img = np.ascontiguousarray(img[::-1])
    for (c0, r0, c1, r1), label in zip(boxes, list(labels) + [""] * len(boxes)):
        cv2.rectangle(img, (int(c0), rows - 1 - int(r1)), (int(c1), rows - 1 - int(r0)), (0, 0, 255), 2)
        if label:
            cv2.putText(img, label, (int(c0), max(12, rows - 1 - int(r1) - 4)), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1)
    with atomic_path(path) as tmp:
        ok, buf = cv2.imencode(".png", img)
        tmp.write_bytes(buf.tobytes())


# ---- OctoMap binary (.bt) ------------------------------------------------------------------------------------

_TREE_DEPTH = 16
_KEY_OFFSET = 1 << 15  # OctoMap's key of coordinate 0
_FREE, _OCCUPIED, _INNER = 1, 2, 3  # 2-bit child codes of the binary format


@numba.njit(cache=True)
def _spread3(v: np.uint64) -> np.uint64:
    """The 16 low bits of v at every third bit (bit i to bit 3i)."""
    v &= np.uint64(0xFFFF)
    v = (v | (v << np.uint64(16))) & np.uint64(0x0000FF0000FF)
    v = (v | (v << np.uint64(8))) & np.uint64(0x00F00F00F00F)
    v = (v | (v << np.uint64(4))) & np.uint64(0x0C30C30C30C3)
    v = (v | (v << np.uint64(2))) & np.uint64(0x249249249249)
    return v


@numba.njit(cache=True)
def octomap_state(occupied: bool) -> np.uint64:
    """The 2-bit leaf code of a known voxel."""
    return np.uint64(_OCCUPIED if occupied else _FREE)


@numba.njit(cache=True)
def octomap_leaf_code(i: int, j: int, k: int, occupied: bool) -> np.uint64:
    """A voxel (i, j, k) as a leaf: the 48-bit Morton code of its OctoMap key (3-bit digits from the top are the
    child indices, x bit 1, y bit 2, z bit 4) shifted up two bits, with its 2-bit state below, so that sorting
    the codes sorts the leaves depth first."""
    x, y, z = np.uint64(i + _KEY_OFFSET), np.uint64(j + _KEY_OFFSET), np.uint64(k + _KEY_OFFSET)
    c = _spread3(x) | (_spread3(y) << np.uint64(1)) | (_spread3(z) << np.uint64(2))
    return (c << np.uint64(2)) | octomap_state(occupied)


@numba.njit(cache=True, nogil=True)
def _preorder(leaves: np.ndarray):
    """The tree's nodes depth first, children in index order, in one pass over the sorted leaves (unique codes):
    each node reserves its two bytes when opened and fills them when closed; a node whose eight children are leaves
    of one state collapses into a leaf of that state (as OctoMap prunes) and gives its bytes back.
    Returns (bytes, node count)."""
    n_leaves = leaves.shape[0]
    opened = _TREE_DEPTH  # the nodes the pass opens, before pruning: the buffer's size
    for n in range(1, n_leaves):
        diff = (leaves[n] ^ leaves[n - 1]) >> np.uint64(2)
        shared = _TREE_DEPTH - 1
        while diff >> np.uint64(3 * (_TREE_DEPTH - shared)) != 0:
            shared -= 1
        opened += _TREE_DEPTH - 1 - shared
    out = np.empty(2 * opened, np.uint8)
    pos = np.zeros(_TREE_DEPTH, np.int64)  # per open node at depth d (0 = root): where its two bytes go
    desc = np.zeros(_TREE_DEPTH, np.uint32)
    count = np.zeros(_TREE_DEPTH, np.int64)
    digit = np.zeros(_TREE_DEPTH, np.int64)  # the child index of the open node at depth d in its parent
    w = 0
    leaf_children = 0  # leaf codes in the descriptors written
    depth = -1  # the deepest open node
    code = np.uint64(0)
    for n in range(n_leaves + 1):
        shared = -1  # the deepest node this leaf shares with the previous one; -1: close all
        if n < n_leaves:
            prev = code
            code = leaves[n] >> np.uint64(2)
            if n > 0:
                shared = _TREE_DEPTH - 1
                while (code ^ prev) >> np.uint64(3 * (_TREE_DEPTH - shared)) != 0:
                    shared -= 1
        while depth > shared:
            d = desc[depth]
            state = 3
            if count[depth] == 8 and (d == 0xAAAA or d == 0x5555):
                state = _OCCUPIED if d == 0xAAAA else _FREE
                w = pos[depth]
                leaf_children -= 8
            else:
                out[pos[depth]] = d & 0xFF
                out[pos[depth] + 1] = d >> 8
            if depth > 0:
                desc[depth - 1] |= np.uint32(state) << np.uint32(2 * digit[depth])
                count[depth - 1] += 1
                if state != 3:
                    leaf_children += 1
            depth -= 1
        if n == n_leaves:
            break
        while depth < _TREE_DEPTH - 1:
            depth += 1
            pos[depth] = w
            w += 2
            desc[depth] = 0
            count[depth] = 0
            digit[depth] = (code >> np.uint64(3 * (_TREE_DEPTH - depth))) & np.uint64(7)
        desc[depth] |= np.uint32(leaves[n] & np.uint64(3)) << np.uint32(2 * (code & np.uint64(7)))
        count[depth] += 1
        leaf_children += 1
    return out[:w], w // 2 + leaf_children


def octree_binary(leaves: np.ndarray) -> tuple[bytes, int]:
    """The data section of an OctoMap binary tree of the known voxels (sorted, unique octomap_leaf_code values),
    pruned, and its node count.

    Every node is two bytes of 2-bit child codes, child i in bits 2i (low) and 2i+1 (high): low only = free leaf,
    high only = occupied leaf, both = inner node, none = unknown; nodes are written depth first with children
    in index order, as OcTree::writeBinaryData does.
    """
    data, size = _preorder(np.ascontiguousarray(leaves, np.uint64))
    return data.tobytes(), int(size)


def write_octomap_bt(path: Path, leaves: np.ndarray, resolution: float) -> None:
    """An OctoMap .bt file (occupied / free state per voxel: sorted octomap_leaf_code values) that OctoMap's own
    tools load."""
    data, size = octree_binary(leaves)
    header = f"# Octomap OcTree binary file\nid OcTree\nsize {size}\nres {resolution}\ndata\n"
    with atomic_path(path) as tmp:
        tmp.write_bytes(header.encode() + data)


def write_coloured_mesh(folder: Path, vertices: np.ndarray, faces: np.ndarray, colours: np.ndarray) -> None:
    """model.glb, model.obj (vertex colours after each v, as MeshLab and CloudCompare read them) and model.ply,
    each written atomically."""
    import trimesh

    mesh = trimesh.Trimesh(vertices, faces, vertex_colors=colours, process=False)
    with atomic_path(folder / "model.glb") as tmp:
        tmp.write_bytes(trimesh.exchange.gltf.export_glb(trimesh.Scene(mesh)))
    with atomic_path(folder / "model.obj") as tmp:
        tmp.write_text(trimesh.exchange.obj.export_obj(mesh, include_color=True, include_texture=False))
    with atomic_path(folder / "model.ply") as tmp:
        tmp.write_bytes(trimesh.exchange.ply.export_ply(mesh))
