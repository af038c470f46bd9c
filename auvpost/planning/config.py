"""Configuration of the planners (section `plan` of auvpost.yaml): the vehicle's and the sensors' limits, and each
planner's options. Lengths m, angles deg, speeds m/s. Depth is −z of the world frame (ENU, z = 0 at the surface)."""

from __future__ import annotations

from dataclasses import dataclass, field

from auvpost.errors import check_options


@dataclass
class VehicleLimits:
    speed: float = 1.2  # m/s, cruise speed (mission durations)
    turn_radius: float = 4.0  # m, minimum horizontal turn radius; 0 for a hovering vehicle
    min_altitude: float = 2.0  # m above the seabed / the structures (from the elevation map)
    max_depth: float = 300.0  # m
    min_depth: float = 1.0  # m, stays submerged
    safety_distance: float = 2.0  # m, least clearance to any occupied voxel

    def __post_init__(self) -> None:
        check_options(self, positive=("speed", "max_depth"),
                      non_negative=("turn_radius", "min_altitude", "min_depth", "safety_distance"))


@dataclass
class SensorLimits:
    mbes_swath_deg: float = 120.0  # full fan of the multibeam
    camera_hfov_deg: float = 70.0  # sets the photo footprint of `plan photo` (the audit uses the logged intrinsics)
    camera_min_range: float = 1.0  # m, closer images are out of focus / overexposed
    camera_max_range: float = 6.0  # m, farther images are lost in the attenuation
    camera_max_incidence_deg: float = 60.0  # between the viewing ray and the surface normal
    scanner_range: float = 20.0  # m, the 3D scanner of `plan scan` (a profiling sonar or laser)
    scanner_hfov_deg: float = 90.0
    scanner_vfov_deg: float = 60.0

    def __post_init__(self) -> None:
        check_options(self, positive=("mbes_swath_deg", "camera_hfov_deg", "camera_max_range", "camera_max_incidence_deg", "scanner_range", "scanner_hfov_deg", "scanner_vfov_deg"),
                      non_negative=("camera_min_range",))


@dataclass
class SurveyConfig:
    altitude: float = 8.0  # m above the seabed (sets the swath width)
    overlap: float = 0.2  # share of the swath shared by neighbouring tracks
    depth: float | None = None  # m, constant survey depth; None = seabed depth − altitude, from the map or the polygon's z

    def __post_init__(self) -> None:
        check_options(self, positive=("altitude",),
                      non_negative=("depth",))


@dataclass
class PhotoConfig:
    altitude: float = 3.0  # m above the object's top
    margin: float = 3.0  # m around the object's footprint
    length_budget: float = 120.0  # m of photo track
    iterations: int = 1500  # RRT expansions
    step: float = 3.0  # m, length of an RRT edge
    goal_bias: float = 0.3  # share of samples drawn from the high-information cells
    yaw_bins: int = 4  # heading discretisation of the visited states (90°, Viswanathan 2017)
    seed: int = 0

    def __post_init__(self) -> None:
        check_options(self, positive=("altitude", "length_budget", "iterations", "step", "yaw_bins"),
                      non_negative=("margin", "goal_bias"))


@dataclass
class ScanConfig:
    resolution: float = 0.5  # m, voxels of the NBV map
    safety_distance: float = 6.0  # m, as in the paper's breakwater simulation
    turn_radius: float = 0.0  # m; 0: the scanning vehicle hovers (Girona 500 in Palomeras 2019)
    candidates: int = 120  # viewpoints sampled per iteration
    max_views: int = 40
    min_gain: float = 0.1  # stop when the best view would reveal less than this share of the first one's unknown
    # (0: only max_views stops the loop)
    band: float = 2.0  # m beyond the safety distance where views are sampled first (the whole region when none
    # there is worth it; 0: the whole region from the start): tuned on breakwater seeds 3-4 over 2/4/6 m
    # (benchmarks/bench_nbv.py)
    w_d: float = 0.4  # distance term weight (near is better): tuned with band on seeds 3-4
    w_f: float = 0.5  # frontier: unknown voxels revealed
    w_ct: float = 0.1  # contour following: occupied surface seen
    rays_h: int = 48  # scanner rays per view, horizontal × vertical
    rays_v: int = 32
    seed: int = 0

    def __post_init__(self) -> None:
        check_options(self, positive=("resolution", "candidates", "max_views", "rays_h", "rays_v"),
                      non_negative=("safety_distance", "turn_radius", "band", "w_d", "w_f", "w_ct", "min_gain"))


@dataclass
class AuditConfig:
    min_views: int = 3  # views photogrammetry needs per surface point
    margin: float = 1.0  # m around the object when its surface comes from the map

    def __post_init__(self) -> None:
        check_options(self, positive=("min_views",),
                      non_negative=("margin",))


@dataclass
class PlanConfig:
    vehicle: VehicleLimits = field(default_factory=VehicleLimits)
    sensors: SensorLimits = field(default_factory=SensorLimits)
    survey: SurveyConfig = field(default_factory=SurveyConfig)
    photo: PhotoConfig = field(default_factory=PhotoConfig)
    scan: ScanConfig = field(default_factory=ScanConfig)
    audit: AuditConfig = field(default_factory=AuditConfig)
    sample_spacing: float = 0.25  # m between the points of a planned path (and of the validator's checks)
