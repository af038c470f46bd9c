"""Configuration of the report (section `report` of auvpost.yaml)."""

from __future__ import annotations

from dataclasses import dataclass

from auvpost.errors import check_options


@dataclass
class ReportConfig:
    dpi: int = 100  # figure resolution
    occupancy_slices: int = 3  # horizontal slices of the voxel map, from the seabed up through the objects
    views: bool = True  # interactive 3D views (plotly.js, ~4.6 MB inlined); false: figures only, a lighter page
    view_triangles: int = 40000  # the 3D model view's mesh is decimated to this (the page's weight: ~1.5 MB)
    view_voxels: int = 30000  # occupied voxels shown in the 3D scene view at most
    view_track_points: int = 3000  # points per track (navigation, truth, plans) in the 3D scene view
    pdf: bool = False  # also print the report to report.pdf (headless Chromium)

    def __post_init__(self) -> None:
        check_options(self, positive=("dpi", "view_triangles", "view_voxels", "view_track_points"),
                      non_negative=("occupancy_slices",))
