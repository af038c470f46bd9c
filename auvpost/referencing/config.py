"""Configuration of `auvpost reference` (section `reference` of auvpost.yaml). Lengths m, angles deg."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum

from auvpost.errors import check_options
from auvpost.vision.settings import StereoSettings


class Method(StrEnum):
    CLIQUE = "clique"  # consistency graph + maximum clique (default)
    EXHAUSTIVE = "exhaustive"  # the paper's structural-coherence search, with a check budget per frame


@dataclass
class ReferenceConfig:
    method: Method = Method.CLIQUE
    start: float | None = None  # s, header time: first stereo pair used
    stop: float | None = None
    max_range: float = 8.0  # m: CPs farther from the camera are not expected in the images
    image_margin: int = 8  # px: CPs projected closer than this to the border are not in view
    min_points: int = 5  # identified CPs a frame needs under the database prior (3 fix a pose but leave no check;
    # tuned on the held-out set of benchmarks/accuracy.py: with 4, chance 4-CP matches inside the wide database gate
    # made 1-4 wrong identifications per dive, with 5 one in five dives; the sample is unchanged)
    prior_k: float = 3.0  # σ of the a-priori gate: a cloud point may be CP i only within this many σ of where the
    # navigation and the object database put CP i; the referenced pose must lie within it too
    nav_sigma: float | None = None  # m, 1-σ of the navigation position; None = from the logged covariance
    nav_heading_sigma_deg: float = 1.0  # 1-σ of the navigation heading; with the database's yaw σ it bounds how
    # far the object's axes may turn from the prior, which makes CP pairs agree as vectors, not only in length
    tracking_window: float = 10.0  # s: a frame left unreferenced is retried with the object pose of the nearest
    # referenced frame within this time (the navigation's relative accuracy over seconds is far better than its
    # absolute accuracy or the database's)
    tracking_sigma: float = 0.03  # m, 1-σ of that pose carried over ...
    tracking_drift: float = 0.01  # m/s ... growing with the time between the frames
    tracking_heading_sigma_deg: float = 0.5
    tracking_min_points: int = 3  # the tight gate makes 3 identified CPs safe
    track_min_ncc: float = 0.5  # under the tracking prior a CP may only be a cloud point whose patch correlates
    # this well with the CP's patch in a nearby referenced frame: a CP is tracked, not found anew
    same_pose_tolerance: float = 0.1  # m: assignments whose poses place every CP within this are one answer
    exhaustive_max_checks: int = 200_000  # subsets sorted or compared per frame (about 2 s on the 2-core CI machine)
    refine_min_rate: float = 0.5  # --refine-model keeps the CPs identified in at least this share of the frames
    # that had them in view
    stereo: StereoSettings = field(default_factory=StereoSettings)

    def __post_init__(self) -> None:
        check_options(self, positive=("max_range", "min_points", "prior_k", "nav_sigma", "tracking_sigma",
                                       "tracking_min_points", "same_pose_tolerance", "exhaustive_max_checks"),
                      non_negative=("start", "stop", "image_margin", "nav_heading_sigma_deg", "tracking_window",
                                    "tracking_drift", "tracking_heading_sigma_deg", "track_min_ncc", "refine_min_rate"))
