"""Configuration of the report (section `report` of auvpost.yaml)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class ReportConfig:
    dpi: int = 100  # figure resolution
    occupancy_slices: int = 3  # horizontal slices of the voxel map, from the seabed up through the objects
