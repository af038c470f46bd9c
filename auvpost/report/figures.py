"""Figures of the report, drawn with matplotlib off-screen, returned as PNG bytes."""

from __future__ import annotations

import io

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from PIL import Image  # noqa: E402


def _png(fig, dpi: int) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight")
    plt.close(fig)
    return buf.getvalue()


def trajectory(nav: np.ndarray, truth: np.ndarray | None, detections: list[dict], dpi: int) -> bytes:
    """Top view of the navigation track (and the true one), with the detected objects."""
    fig, ax = plt.subplots(figsize=(7, 6))
    ax.plot(nav[:, 1], nav[:, 2], lw=1.0, label="navigation")
    if truth is not None and len(truth):
        ax.plot(truth[:, 1], truth[:, 2], lw=0.8, ls="--", label="truth")
    for d in detections:
        (x0, y0), (x1, y1) = d["bbox_min"][:2], d["bbox_max"][:2]
        ax.add_patch(plt.Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, ec="red", lw=1.5))
        ax.annotate(d.get("matched_object") or d["id"], (x1, y1), fontsize=8, color="red")
    ax.set_aspect("equal")
    ax.set_xlabel("x east (m)")
    ax.set_ylabel("y north (m)")
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3)
    return _png(fig, dpi)


def nav_error(nav: np.ndarray, truth: np.ndarray, dpi: int) -> bytes:
    """Horizontal and vertical navigation error against the truth over time."""
    t = nav[:, 0] - nav[0, 0]
    fig, ax = plt.subplots(figsize=(7, 3))
    ax.plot(t, np.hypot(nav[:, 1] - truth[:, 1], nav[:, 2] - truth[:, 2]), lw=0.8, label="horizontal")
    ax.plot(t, np.abs(nav[:, 3] - truth[:, 3]), lw=0.8, label="vertical")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("error (m)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return _png(fig, dpi)


def referencing(t: np.ndarray, nav_error: np.ndarray, sigma: np.ndarray, truth_error: np.ndarray | None, dpi: int) -> bytes:
    """The logged navigation against stereo referencing over time, with the referencing's own σ (and its error
    against the truth when known)."""
    fig, ax = plt.subplots(figsize=(7, 3))
    ax.plot(t, nav_error, "o", ms=3, label="navigation − referenced position")
    ax.plot(t, sigma, "_", ms=6, label="referencing σ (predicted)")
    if truth_error is not None:
        ax.plot(t, truth_error, "x", ms=3, label="referenced − true position")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("m")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return _png(fig, dpi)


def grid(values: np.ndarray, extent: tuple[float, float, float, float], title: str, unit: str, detections: list[dict],
         dpi: int, shade: np.ndarray | None = None) -> bytes:
    """A raster (row 0 south) with the detections boxed; with a hillshade, its colours shaded by it (relief)."""
    fig, ax = plt.subplots(figsize=(7, 6))
    valid = np.isfinite(values)
    lo, hi = np.percentile(values[valid], [1, 99]) if valid.any() else (0.0, 1.0)
    mappable = matplotlib.cm.ScalarMappable(matplotlib.colors.Normalize(lo, hi), "viridis")
    rgba = mappable.to_rgba(np.where(valid, values, lo))
    if shade is not None:
        rgba[..., :3] *= (0.35 + 0.65 * np.nan_to_num(shade))[..., None]
    rgba[..., 3] = valid
    ax.imshow(rgba, origin="lower", extent=extent, interpolation="nearest")
    fig.colorbar(mappable, ax=ax, label=unit, shrink=0.8)
    for d in detections:
        (x0, y0), (x1, y1) = d["bbox_min"][:2], d["bbox_max"][:2]
        ax.add_patch(plt.Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, ec="red", lw=1.5))
    ax.set_title(title)
    ax.set_xlabel("x east (m)")
    ax.set_ylabel("y north (m)")
    return _png(fig, dpi)


def mosaic(path, contacts: list[dict], dpi: int) -> bytes:
    """The side-scan mosaic (grey, its projected CRS) with the contacts ringed and named."""
    import rasterio

    with rasterio.open(path) as ds:
        step = max(1, int(np.ceil(max(ds.width, ds.height) / 1600)))  # an overview's worth of cells for the page
        values = ds.read(1, out_shape=(ds.height // step, ds.width // step))
        b = ds.bounds
        crs = ds.crs.to_string()
    fig, ax = plt.subplots(figsize=(7, 6))
    ax.imshow(np.clip(np.nan_to_num(values, nan=0.0) / 3.0, 0, 1), cmap="gray", extent=(b.left, b.right, b.bottom, b.top),
              interpolation="nearest")
    for c in contacts:
        ax.add_patch(plt.Circle((c["x"], c["y"]), 2.0, fill=False, ec="red", lw=1.5))
        ax.annotate(c["id"], (c["x"], c["y"]), xytext=(4, 4), textcoords="offset points", color="red", fontsize=8)
    ax.set_title(f"side-scan mosaic, {crs}")
    ax.set_xlabel("easting (m)")
    ax.set_ylabel("northing (m)")
    ax.ticklabel_format(useOffset=False, style="plain")
    ax.tick_params(axis="x", labelrotation=45)
    return _png(fig, dpi)


def picture(pixels: np.ndarray, width: int) -> bytes:
    """An image (a waterfall, a snippet of it) as PNG, scaled to a width in pixels."""
    image = Image.fromarray(pixels)
    scale = width / image.width
    image = image.resize((width, max(1, int(round(image.height * scale)))), Image.NEAREST if scale > 1 else Image.BILINEAR)
    buf = io.BytesIO()
    image.save(buf, format="PNG")
    return buf.getvalue()


def plans(elevation: np.ndarray, extent: tuple[float, float, float, float], paths: dict[str, np.ndarray],
          detections: list[dict], dpi: int) -> bytes:
    """The planned tracks over the elevation map."""
    fig, ax = plt.subplots(figsize=(7, 6))
    im = ax.imshow(elevation, origin="lower", extent=extent, cmap="gray")
    fig.colorbar(im, ax=ax, label="z (m)", shrink=0.8)
    for name, path in paths.items():
        ax.plot(path[:, 0], path[:, 1], lw=1.0, label=name)
    for d in detections:
        (x0, y0), (x1, y1) = d["bbox_min"][:2], d["bbox_max"][:2]
        ax.add_patch(plt.Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, ec="red", lw=1.0))
    ax.set_aspect("equal")
    ax.legend(loc="best", fontsize=7)
    ax.set_title("plans for the next dive")
    ax.set_xlabel("x east (m)")
    ax.set_ylabel("y north (m)")
    return _png(fig, dpi)


def occupancy_slices(slices: list[tuple[float, np.ndarray, tuple[float, float, float, float]]], dpi: int) -> bytes:
    """Horizontal slices of the voxel map: occupied, free and unknown voxels at several heights."""
    fig, axes = plt.subplots(1, len(slices), figsize=(4 * len(slices), 4), squeeze=False)
    cmap = matplotlib.colors.ListedColormap(["#dddddd", "#6fa8dc", "#cc0000"])
    for ax, (z, img, extent) in zip(axes[0], slices):
        ax.imshow(img, origin="lower", extent=extent, cmap=cmap, vmin=0, vmax=2, interpolation="nearest")
        ax.set_title(f"z = {z:.1f} m (grey unknown, blue free, red occupied)", fontsize=8)
        ax.set_aspect("equal")
    return _png(fig, dpi)


def timings(steps: dict[str, float], dpi: int) -> bytes:
    fig, ax = plt.subplots(figsize=(6, 0.5 + 0.4 * len(steps)))
    ax.barh(list(steps), list(steps.values()))
    ax.set_xlabel("seconds")
    return _png(fig, dpi)
