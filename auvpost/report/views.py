"""The report's interactive 3D views — plotly, whose JavaScript the page inlines once, so it opens offline — and a
still image of each (matplotlib) for print and PDF, where a WebGL canvas does not print."""

from __future__ import annotations

import io
from dataclasses import dataclass, field
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import plotly.graph_objects as go  # noqa: E402
import plotly.io as pio  # noqa: E402
import plotly.offline  # noqa: E402
from mpl_toolkits.mplot3d.art3d import Poly3DCollection  # noqa: E402

from auvpost.report.errors import ReportError  # noqa: E402

# the 12 edges of a box, as indices into its 8 corners (bit 0: x, bit 1: y, bit 2: z)
BOX_EDGES = [(0, 1), (2, 3), (4, 5), (6, 7), (0, 2), (1, 3), (4, 6), (5, 7), (0, 4), (1, 5), (2, 6), (3, 7)]
PLOT_CONFIG = {"displaylogo": False, "responsive": True}


@dataclass
class Mesh:
    vertices: np.ndarray  # (V, 3) world m
    triangles: np.ndarray  # (T, 3) int
    colours: np.ndarray  # (V, 3) in [0, 1]


@dataclass
class SceneData:
    """What the scene view shows, all in the dive's world frame (ENU, m)."""

    voxels: np.ndarray | None = None  # (N, 3) occupied voxel centres
    nav: np.ndarray | None = None  # (N, 3) navigation track
    truth: np.ndarray | None = None  # (N, 3) true track
    plans: dict[str, np.ndarray] = field(default_factory=dict)  # name → (N, 3) planned track
    boxes: list[tuple[str, np.ndarray, np.ndarray]] = field(default_factory=list)  # (label, min, max)


def plotly_script() -> str:
    """plotly.js itself, inlined (about 4.6 MB): the page fetches nothing."""
    return f"<script>{plotly.offline.get_plotlyjs()}</script>"


def load_mesh(path: Path, max_triangles: int) -> Mesh:
    """A PLY mesh with vertex colours, decimated (quadric) to at most max_triangles for the page's weight."""
    import open3d as o3d

    mesh = o3d.io.read_triangle_mesh(str(path))
    if len(mesh.triangles) == 0:
        raise ReportError(f"the model {path} has no triangles", hint="rerun `auvpost reconstruct --force`")
    if len(mesh.triangles) > max_triangles:
        mesh = mesh.simplify_quadric_decimation(max_triangles)
    colours = np.asarray(mesh.vertex_colors) if mesh.has_vertex_colors() else np.full((len(mesh.vertices), 3), 0.7)
    return Mesh(np.asarray(mesh.vertices), np.asarray(mesh.triangles), colours)


def decimate(points: np.ndarray, count: int) -> np.ndarray:
    """At most count of the points, evenly spaced in their order (tracks stay tracks, clouds stay uniform)."""
    if len(points) <= count:
        return points
    return points[np.linspace(0, len(points) - 1, count).round().astype(int)]


def _corners(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    return np.array([[(hi if b & 1 else lo)[0], (hi if b & 2 else lo)[1], (hi if b & 4 else lo)[2]] for b in range(8)])


def _box_lines(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """The box's edges as one polyline with NaN breaks (plotly draws it as one trace)."""
    c = _corners(lo, hi)
    return np.concatenate([np.vstack([c[a], c[b], [np.nan] * 3]) for a, b in BOX_EDGES])


def _layout(title: str) -> go.Layout:
    return go.Layout(title=title, height=620, margin=dict(l=0, r=0, t=40, b=0), legend=dict(itemsizing="constant"),
                     scene=dict(aspectmode="data", xaxis_title="x east (m)", yaxis_title="y north (m)", zaxis_title="z (m)"))


def model_figure(mesh: Mesh, title: str) -> go.Figure:
    v, t = mesh.vertices.astype(np.float32), mesh.triangles.astype(np.int32)  # float32: sub-mm within 10 km of the
    # local frame's origin, and half the bytes of float64
    colours = [f"#{r:02x}{g:02x}{b:02x}" for r, g, b in (mesh.colours * 255).round().astype(int)]
    trace = go.Mesh3d(x=v[:, 0], y=v[:, 1], z=v[:, 2], i=t[:, 0], j=t[:, 1], k=t[:, 2], vertexcolor=colours,
                      flatshading=False, lighting=dict(ambient=0.8, diffuse=0.3, specular=0.05), hoverinfo="skip",
                      name="model")
    return go.Figure([trace], _layout(title))


def scene_figure(data: SceneData, title: str) -> go.Figure:
    traces = []
    if data.voxels is not None and len(data.voxels):
        v = data.voxels.astype(np.float32)
        traces.append(go.Scatter3d(x=v[:, 0], y=v[:, 1], z=v[:, 2], mode="markers", name="occupied voxels",
                                   marker=dict(size=1.5, color=v[:, 2], colorscale="Viridis", opacity=0.8),
                                   hoverinfo="skip"))
    for name, track, style in (("navigation", data.nav, dict(color="#1f77b4", width=3)),
                               ("truth", data.truth, dict(color="#444444", width=2, dash="dash"))):
        if track is not None and len(track):
            traces.append(go.Scatter3d(x=track[:, 0], y=track[:, 1], z=track[:, 2], mode="lines", name=name, line=style))
    for name, path in data.plans.items():
        traces.append(go.Scatter3d(x=path[:, 0], y=path[:, 1], z=path[:, 2], mode="lines", name=f"plan {name}",
                                   line=dict(width=3)))
    for label, lo, hi in data.boxes:
        b = _box_lines(lo, hi)
        traces.append(go.Scatter3d(x=b[:, 0], y=b[:, 1], z=b[:, 2], mode="lines", name=f"box {label}",
                                   line=dict(color="red", width=4)))
    return go.Figure(traces, _layout(title))


def figure_html(fig: go.Figure, div_id: str) -> str:
    """The view's div and the script that draws it (plotly.js comes from plotly_script(), once per page)."""
    return pio.to_html(fig, include_plotlyjs=False, full_html=False, div_id=div_id, config=PLOT_CONFIG)


def _png(fig, dpi: int) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight")
    plt.close(fig)
    return buf.getvalue()


def _equal_axes(ax, points: np.ndarray) -> None:
    lo, hi = np.nanmin(points, axis=0), np.nanmax(points, axis=0)
    ax.set_box_aspect(np.maximum(hi - lo, 1e-3))
    ax.set_xlabel("x east (m)")
    ax.set_ylabel("y north (m)")
    ax.set_zlabel("z (m)")


def model_still(mesh: Mesh, dpi: int, max_triangles: int = 20000) -> bytes:
    """The model from above and to the south-west, each face in its vertices' mean colour."""
    t = mesh.triangles[np.linspace(0, len(mesh.triangles) - 1, min(max_triangles, len(mesh.triangles))).astype(int)]
    fig = plt.figure(figsize=(8, 6))
    ax = fig.add_subplot(projection="3d")
    ax.add_collection3d(Poly3DCollection(mesh.vertices[t], facecolors=mesh.colours[t].mean(axis=1), linewidths=0))
    _equal_axes(ax, mesh.vertices)
    ax.view_init(elev=35, azim=-120)
    return _png(fig, dpi)


def scene_still(data: SceneData, dpi: int) -> bytes:
    fig = plt.figure(figsize=(8, 6))
    ax = fig.add_subplot(projection="3d")
    everything = []
    if data.voxels is not None and len(data.voxels):
        v = data.voxels
        ax.scatter(v[:, 0], v[:, 1], v[:, 2], c=v[:, 2], s=0.3, cmap="viridis", label="occupied voxels")
        everything.append(v)
    for name, track, style in (("navigation", data.nav, dict(color="#1f77b4", lw=1.2)),
                               ("truth", data.truth, dict(color="#444444", lw=0.8, ls="--"))):
        if track is not None and len(track):
            ax.plot(track[:, 0], track[:, 1], track[:, 2], label=name, **style)
            everything.append(track)
    for name, path in data.plans.items():
        ax.plot(path[:, 0], path[:, 1], path[:, 2], lw=1.0, label=f"plan {name}")
        everything.append(path)
    for _, lo, hi in data.boxes:
        b = _box_lines(lo, hi)
        ax.plot(b[:, 0], b[:, 1], b[:, 2], color="red", lw=1.0)
    if everything:
        _equal_axes(ax, np.vstack(everything))
    ax.legend(loc="upper left", fontsize=7)
    ax.view_init(elev=30, azim=-120)
    return _png(fig, dpi)
