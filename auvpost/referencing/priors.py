"""Where an object is believed to be before a frame's stereo is looked at: the database prior (objects.yaml's
pose and σ with the navigation's) and the tracking prior (a nearby referenced frame's pose)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from auvpost.io.objects import ObjectModel
from auvpost.referencing.config import ReferenceConfig
from auvpost.referencing.sets import CpSet

MIN_CLOUD_PRIOR_SIGMA = 0.05  # m: the a-priori gate never gets tighter than this


@dataclass(frozen=True)
class Prior:
    """Where an object is believed to be before a frame's stereo is looked at: world ← object, the k-σ gate of each
    of a set's CPs (m), the 1-σ of the object's heading (rad) and how many CPs a frame must identify under it.
    `database`: objects.yaml's pose and σ with the navigation's; `tracking`: the pose a nearby referenced frame
    gave, carried over by the navigation's short-term (relative) accuracy."""

    world_from_object: np.ndarray
    sigma: float  # m, 1-σ of the position part
    rotation_sigma: float  # rad
    min_points: int
    source: str
    appearance: dict[tuple, np.ndarray] | None = None  # tracking: each CP's image patch (CpSet.point_key → patch)
    # where a nearby referenced frame identified it; a CP may then only be a cloud point that looks like it

    def gate(self, s: CpSet, k: float) -> np.ndarray:
        lever = np.linalg.norm(s.points, axis=1)
        return np.maximum(k * np.sqrt(self.sigma ** 2 + (self.rotation_sigma * lever) ** 2), MIN_CLOUD_PRIOR_SIGMA)


def database_prior(obj: ObjectModel, world_from_object: np.ndarray, nav_sigma: float, cfg: ReferenceConfig) -> Prior:
    sigma = np.sqrt(2 * obj.position_sigma ** 2 + obj.depth_sigma ** 2 + 3 * nav_sigma ** 2)
    return Prior(world_from_object, float(sigma), float(np.deg2rad(np.hypot(obj.yaw_sigma_deg, cfg.nav_heading_sigma_deg))),
                 cfg.min_points, "database")


def carried_sigma(anchor_sigma: float, dt: float, cfg: ReferenceConfig) -> float:
    """1-σ of a position referenced dt s away (its own σ anchor_sigma), carried over by the navigation's
    short-term accuracy."""
    return float(np.hypot(anchor_sigma, cfg.tracking_sigma + cfg.tracking_drift * abs(dt)))


def tracking_prior(world_from_object: np.ndarray, dt: float, anchor_sigma: float, cfg: ReferenceConfig,
                   appearance: dict[tuple, np.ndarray]) -> Prior:
    """The pose a frame referenced dt s away gave (its own σ anchor_sigma), carried over by the navigation, and the
    CPs' appearance in the referenced frames nearby."""
    return Prior(world_from_object, carried_sigma(anchor_sigma, dt, cfg), float(np.deg2rad(cfg.tracking_heading_sigma_deg)),
                 cfg.tracking_min_points, "tracking", appearance)
