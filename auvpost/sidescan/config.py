"""Configuration of the side-scan step (section `sidescan` of auvpost.yaml)."""

from __future__ import annotations

from dataclasses import dataclass

from auvpost.errors import check_options


@dataclass
class SidescanConfig:
    ground_cell: float | None = None  # m per ground-range bin; None: the file's slant-range sample spacing
    mosaic_resolution: float = 0.1  # m, the mosaic's cells
    crs: str | None = None  # the mosaic's projected CRS (EPSG:NNNN); None: the UTM zone of the data
    shadow: float = 0.35  # a contact's shadow: darker than this share of the seabed's level (normalised)
    highlight: float = 1.6  # its highlight, within 2 m before the shadow: brighter than this
    min_shadow_area: float = 0.5  # m²
    min_height: float = 0.2  # m, from the shadow's length
    nadir: float = 1.0  # m of ground range either side of the track whose glare is neither shadow nor highlight
    merge: float = 2.0  # m: one object's shadow parts closer than this are one contact (masts, rails, the hull)
    max_extent: float = 15.0  # m: the widest object across track whose highlight is sought before its shadow
    max_turn: float = 5.0  # deg: a look whose heading turns more over its pings is smeared by the turn, left out

    def __post_init__(self) -> None:
        check_options(self, positive=("ground_cell", "mosaic_resolution", "shadow", "highlight", "merge", "max_extent", "max_turn"),
                      non_negative=("min_shadow_area", "min_height", "nadir"))
