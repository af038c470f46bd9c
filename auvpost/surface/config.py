"""Configuration of `auvpost model` (section `model` of auvpost.yaml). Lengths m."""

from __future__ import annotations

from dataclasses import dataclass

from auvpost.errors import check_options


@dataclass
class ModelConfig:
    object: str | None = None  # model this object (id in objects.yaml or a map detection) and crop to it; None: all
    region_margin: float = 1.0  # m around the object's box: returns kept, the model cropped
    spacing: float | None = None  # m: returns thinned to one per cube of this edge; None: the map's voxel / 2
    register_sweeps: bool = True  # a 3D scanner's sweeps registered onto each other (the navigation as the prior)
    outlier_neighbours: int = 16  # statistical outlier filter: a return whose mean distance to its neighbours is
    outlier_std: float = 2.5  # more than this many σ above the average is dropped (a stray echo, a fish)
    normal_radius: float | None = None  # m: normals fitted over this radius; None: 4 × spacing
    poisson_depth: int = 9  # screened Poisson octree depth
    trim_distance: float | None = None  # m: surface farther than this from every return is cut (Poisson fills the
    #                                     holes it cannot see); None: 3 × spacing
    target_triangles: int = 200_000
    texture: bool = True  # texture from the dive's cameras where they saw the surface (the rest keeps its height colour)
    texture_size: int = 2048  # texels a side
    texture_views: int = 60  # images at most, evenly in time among those that see the box (navigation poses)

    def __post_init__(self) -> None:
        check_options(self, positive=("spacing", "outlier_neighbours", "outlier_std", "normal_radius", "poisson_depth",
                                      "trim_distance", "target_triangles", "texture_size", "texture_views"),
                      non_negative=("region_margin",))
