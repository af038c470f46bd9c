"""Configuration of the map step (section `map` of auvpost.yaml)."""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

from auvpost.errors import check_options


class Aperture(StrEnum):
    """Where a beam read from intensity profiles (scanning, imaging sonar) puts its return across its vertical
    aperture: its first echo comes from the nearest surface anywhere in the aperture."""

    CENTRE = "centre"  # on the beam's axis: right for walls the head faces (a scanning sonar in a tank)
    LOWER_EDGE = "lower_edge"  # on the aperture's lower edge (the sensor's −z side): right over a seabed below a
    #                            down-tilted forward-looking sonar, whose nearest point lies on the steepest ray
    FAN = "fan"  # on aperture_rays rays spread across it, OctoMap-style, the map's free space left to sort them


@dataclass
class MapConfig:
    resolution: float = 0.1  # m, voxel edge
    p_hit: float = 0.7  # P(occupied | return in voxel), OctoMap's default
    p_miss: float = 0.4  # P(occupied | beam crossed voxel)
    clamp_min: float = 0.1192  # probability clamping, as OctoMap (log-odds −2.0)
    clamp_max: float = 0.971  # (log-odds +3.51)
    occupied_threshold: float = 0.5  # P above which a voxel counts as occupied
    elevation_threshold: float = 0.4  # τ: P above which a voxel is the planners' ground (Viswanathan 2017)
    fill_radius: float | None = None  # m: elevation holes filled within it; None = the soundings' spacing
    clear_beyond_max_range: bool = False  # a beam with no return within max range clears free space up to max range
    max_range: float | None = None  # m: returns beyond are not hits; None: the sonar's own limit (the message's
    #                                  range_max, else ingest.sonar_max_range; none for a survey file's soundings)
    nav_sigma: float | None = None  # m: σ of the information map's Gaussian; None = from the nav covariance
    nav_sigma_default: float = 0.3  # m: σ when the log has no covariance and none is given
    detection_k: float = 6.0  # a cell is "high information" above median + k · MAD-σ of the map
    min_object_area: float = 1.0  # m²: smaller high-information regions are noise
    min_object_height: float = 0.3  # m above the surrounding seabed
    static_pose: list[float] | None = None  # x y z qx qy qz qw of a fixed-mount sonar (tank, tripod); skips nav
    aperture: Aperture = Aperture.CENTRE  # where along a profile beam's vertical aperture its return is placed
    aperture_rays: int = 9  # rays across the aperture for Aperture.FAN
    vertical_aperture_deg: float = 20.0  # its full width where the message does not say (ping_info.tx_beamwidths)

    def __post_init__(self) -> None:
        check_options(self, positive=("resolution", "fill_radius", "max_range", "nav_sigma", "nav_sigma_default", "detection_k",
                                      "aperture_rays", "vertical_aperture_deg"),
                      non_negative=("min_object_area", "min_object_height"),
                      probability=("p_hit", "p_miss", "clamp_min", "clamp_max", "occupied_threshold", "elevation_threshold"))
