"""The records every hydrographic reader yields: swath pings as the file states them, and its record counts."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True, slots=True)
class SwathPing:
    """One swath (one receive fan) of a multibeam ping, with the soundings the file itself computed.

    Soundings are relative to the ping's reference point in the heading-aligned, level frame the formats share
    (x forward along the heading, y to starboard); their depths are below the water level (positive down), so
    they are what the file states, attitude, refraction and installation offsets already applied.
    """

    t: float  # s, UTC (POSIX)
    lon: float  # deg, of the reference point
    lat: float  # deg
    heading: float  # deg clockwise from true north
    ref_height: float  # m: the reference point above the water level (ENU z of the soundings' origin)
    along: np.ndarray  # (N,) m forward
    across: np.ndarray  # (N,) m to starboard
    depth: np.ndarray  # (N,) m below the water level
    valid: np.ndarray  # (N,) bool: a detection the sonar or the file's processing did not reject
    intensity: np.ndarray  # (N,) backscatter as the file gives it (dB), NaN where none
    travel_time: np.ndarray  # (N,) s two-way, NaN where none
    sonar: str = ""  # the echosounder model
    geographic: np.ndarray | None = None  # (N, 2) lon, lat (deg) of each sounding, where the file states them

    @property
    def beam_count(self) -> int:
        return int(self.depth.shape[0])


@dataclass
class RecordCount:
    """One record type of a file: its count and what auvpost uses it for."""

    name: str  # the format's own name, e.g. "#MRZ" or "X (XYZ 88)"
    description: str
    count: int = 0
    role: str = "other"  # "sonar" | "navigation" | "attitude" | "sound_speed" | "other"


@dataclass
class FileSummary:
    """What `auvpost info` says about one hydrographic file."""

    path: str
    format: str
    sonar: str = ""
    records: dict[str, RecordCount] = field(default_factory=dict)
    beams_per_ping: list[int] = field(default_factory=list)  # distinct values, as stated by the ping records
    first_t: float = float("inf")
    last_t: float = float("-inf")
    lon_range: list[float] = field(default_factory=lambda: [float("inf"), float("-inf")])
    lat_range: list[float] = field(default_factory=lambda: [float("inf"), float("-inf")])
    pings: int = 0

    def count(self, name: str, description: str, role: str) -> None:
        entry = self.records.setdefault(name, RecordCount(name, description, role=role))
        entry.count += 1

    def saw_ping(self, ping: SwathPing) -> None:
        self.pings += 1
        self.first_t, self.last_t = min(self.first_t, ping.t), max(self.last_t, ping.t)
        if ping.beam_count not in self.beams_per_ping:
            self.beams_per_ping.append(ping.beam_count)
        self.saw_position(ping.lon, ping.lat)
        self.sonar = self.sonar or ping.sonar

    def saw_position(self, lon: float, lat: float) -> None:
        if np.isfinite(lon) and np.isfinite(lat):
            self.lon_range = [min(self.lon_range[0], lon), max(self.lon_range[1], lon)]
            self.lat_range = [min(self.lat_range[0], lat), max(self.lat_range[1], lat)]
