"""A hydrographic survey as one input: a .kmall, .all or .gsf file, or a folder of lines of one format, read as a
dive log is (auvpost map and the pipelines take either). Positions are projected into a local grid of a projected
CRS (the data's UTM zone unless one is chosen), whose origin is the first ping's position to the whole metre."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np

from auvpost.io.bag import ReadOptions, declared_grid, find_log
from auvpost.io.errors import IngestError
from auvpost.io.geo import LocalGrid
from auvpost.io.hydro import emall, gsf, kmall
from auvpost.io.hydro.records import FileSummary, SwathPing
from auvpost.geometry import quat_to_matrix
from auvpost.io.nav import GapPolicy, NavTrack
from auvpost.io.records import NavSample, Role, SonarPing, TopicInfo
from auvpost.io.tf import TfTree

READERS = {kmall.SUFFIX: kmall, emall.SUFFIX: emall, gsf.SUFFIX: gsf}
FRAME = "survey_enu"  # the local grid: x east, y north (of the projected CRS's grid), z up from the water level
_ROLES = {"sonar": Role.SONAR, "navigation": Role.NAVIGATION, "attitude": Role.IMU}


def survey_files(path: Path) -> list[Path] | None:
    """The hydrographic files at path (a file, or a folder of lines of one format, by name), None if it holds none
    or is a dive folder (a ROS log in it comes first: a simulated dive carries its GSF beside its log)."""
    path = Path(path)
    if path.is_file():
        return [path] if path.suffix.lower() in READERS else None
    if not path.is_dir():
        return None
    try:
        find_log(path)
        return None
    except IngestError:
        pass
    found = sorted(p for p in path.iterdir() if p.is_file() and p.suffix.lower() in READERS)
    if not found:
        return None
    kinds = sorted({p.suffix.lower() for p in found})
    if len(kinds) > 1:
        raise IngestError(f"{path} holds survey files of several formats ({', '.join(kinds)})",
                          hint="keep one format per folder (the same lines exported twice would be mapped twice)")
    return found


def _reader(path: Path):
    return READERS[path.suffix.lower()]


def _yaw_quaternion(grid_heading_deg: float) -> np.ndarray:
    """Body (x forward, y port, z up) → ENU for a level vehicle on a grid heading (deg clockwise from grid north)."""
    yaw = np.deg2rad(90.0 - grid_heading_deg)
    return np.array([0.0, 0.0, np.sin(yaw / 2), np.cos(yaw / 2)])


class SurveyLog:
    """An open survey (see the module); the same accessors as DiveLog where a survey has them. Streams: only the
    navigation track (a few floats per ping) is held."""

    def __init__(self, path: Path, *, options: ReadOptions | None = None) -> None:

        files = survey_files(path)
        if files is None:
            raise IngestError(f"{path} holds no .kmall, .all or .gsf file", hint="give a survey file or a folder of lines")
        self.path = Path(path)
        self.files = files
        self.options = options or ReadOptions()
        self.georef: LocalGrid | None = None
        self._summaries: list[FileSummary] | None = None
        self._track: NavTrack | None = None

    def __enter__(self) -> SurveyLog:
        first = next(self.swaths(), None)
        if first is None:
            raise IngestError(f"{self.path} has no multibeam pings with a position",
                              hint="check that the file holds ping records (#MRZ, XYZ 88, GSF swath pings) and positions")
        self.georef = declared_grid(self.options) or LocalGrid.at(first.lon, first.lat, crs=self.options.crs)
        return self

    def __exit__(self, *exc: object) -> None:
        return None

    # ---- what the survey holds -------------------------------------------------------------------------------

    def summaries(self) -> list[FileSummary]:
        """Per file: record counts, beams per ping, times and extent (one pass over the survey, kept)."""
        if self._summaries is None:
            self._summaries = [_reader(f).summary(f) for f in self.files]
        return self._summaries

    def topics(self) -> list[TopicInfo]:
        """Each record type as a topic: its count over the survey and what auvpost uses it for."""
        merged: dict[str, TopicInfo] = {}
        span = {}
        for s in self.summaries():
            for name, rec in s.records.items():
                info = merged.setdefault(name, TopicInfo(name=name, msgtype=f"{s.format} {rec.description}".strip(),
                                                         count=0, role=_ROLES.get(rec.role, Role.OTHER)))
                info.count += rec.count
            span[s.path] = (s.first_t, s.last_t)
        duration = sum(max(0.0, b - a) for a, b in span.values())
        for info in merged.values():
            info.rate_hz = info.count / duration if duration > 0 else 0.0
        return sorted(merged.values(), key=lambda t: t.name)

    @property
    def start_time(self) -> float:
        return min(s.first_t for s in self.summaries())

    @property
    def end_time(self) -> float:
        return max(s.last_t for s in self.summaries())

    def topic_for(self, role: Role, *, required: bool = True) -> str | None:
        """The record type of a role; every ping carries the position it was taken at, so the ping records serve
        as the navigation where the file has no position records."""
        names = {t.role: t.name for t in reversed(self.topics())}
        name = names.get(role) or (names.get(Role.SONAR) if role is Role.NAVIGATION else None)
        if name is None and required:
            raise IngestError(f"no {role.value} records in {self.path}", hint="a survey file gives its pings and positions only")
        return name

    # ---- streams ---------------------------------------------------------------------------------------------

    def swaths(self) -> Iterator[SwathPing]:
        """Every ping of every file in time order of the files (by their first ping), each as the file states it."""
        for f in self.files:
            yield from _reader(f).pings(f)

    def _placed(self) -> Iterator[tuple[SwathPing, np.ndarray, np.ndarray]]:
        """(ping, its reference point in the local grid, body → grid quaternion)."""
        grid = self.georef
        for ping in self.swaths():
            e, n = grid.to_map(ping.lon, ping.lat)
            heading = float(grid.grid_heading(ping.lon, ping.lat, ping.heading)[0])
            position = np.array([float(e) - grid.origin[0], float(n) - grid.origin[1], ping.ref_height])
            yield ping, position, _yaw_quaternion(heading)

    def navigation(self) -> Iterator[NavSample]:
        """The reference point's pose at every ping, in time order (ping records are not always written in it):
        as the file placed it, level (the soundings are already corrected for roll and pitch), on its grid
        heading; the swaths of one dual-swath ping share one sample."""
        samples = {ping.t: (position, quat) for ping, position, quat in self._placed()}
        for t in sorted(samples):
            yield NavSample(t=t, position=samples[t][0], orientation=samples[t][1], covariance=None, frame_id=FRAME)

    def nav_track(self) -> NavTrack:
        """The pings' track, read once (map and sonar() both need it; it is a few floats per ping)."""
        if self._track is None:
            self._track = NavTrack.from_samples(self.navigation(), max_gap=self.options.max_nav_gap)
        return self._track

    def sonar(self, *, start: float | None = None, stop: float | None = None) -> Iterator[SonarPing]:
        """Each ping's soundings as beams: from the reference point at the beam's return time (ping time + its
        two-way travel time, where the file gives it and the pings around cover it; as the map places every
        beam) to where the file put the sounding, in that pose's level, heading-aligned body frame (x forward,
        y port, z up)."""
        track = self.nav_track()
        for ping, position, quat in self._placed():
            if (start is not None and ping.t < start) or (stop is not None and ping.t > stop):
                continue
            offsets = np.nan_to_num(ping.travel_time, nan=0.0)
            offsets = np.where(track.covered(ping.t + offsets), offsets, 0.0)  # the survey's ends, a gap
            origin, rotation, covered = track.interpolate(ping.t + offsets, policy=GapPolicy.SKIP)
            rotation = quat_to_matrix(np.where(covered[:, None], rotation, [0, 0, 0, 1.0]))
            world = _sounding_points(ping, position, quat) - np.nan_to_num(origin)
            v = np.einsum("nji,nj->ni", rotation, world)  # into the body frame at the return time
            r = np.linalg.norm(v, axis=1)
            ok = ping.valid & covered & np.isfinite(r) & (r > 0)
            directions = np.where(ok[:, None], v / np.where(ok, r, 1.0)[:, None], [0.0, 0.0, -1.0])
            yield SonarPing(t=ping.t, frame_id=self.options.body_frame, directions=directions,
                            ranges=np.where(ok, r, np.nan), intensities=ping.intensity, valid=ok,
                            angles=np.arctan2(-v[:, 1], -v[:, 2]), time_offsets=offsets)

    def tf_tree(self) -> TfTree:
        """No mounts: the soundings are already relative to the reference point the positions are of."""
        return TfTree()

    def soundings(self) -> Iterator[np.ndarray]:
        """Per ping, the valid soundings as the file states them, in the local grid: (N, 3) x, y, z (z = −depth)."""
        for ping, position, quat in self._placed():
            yield _sounding_points(ping, position, quat)[ping.valid]


def _sounding_points(ping: SwathPing, position: np.ndarray, quat: np.ndarray) -> np.ndarray:
    """(N, 3) every sounding of a ping in the local grid: along and across on the ping's heading from its
    reference point, at minus its depth."""
    yaw = 2 * np.arctan2(quat[2], quat[3])
    c, s = np.cos(yaw), np.sin(yaw)
    fwd, left = ping.along, -ping.across
    return np.stack([position[0] + c * fwd - s * left, position[1] + s * fwd + c * left, -ping.depth], axis=1)

def survey_info(log: SurveyLog) -> dict:
    """`auvpost info` of a survey: record types as topics (type, count, rate, role), and per file its sonar,
    pings, beams per ping, times and the positions' extent (one streaming pass, the files' own records)."""
    summaries = log.summaries()
    topics = [{"topic": t.name, "type": t.msgtype, "count": t.count, "rate_hz": round(t.rate_hz, 3), "role": t.role.value}
              for t in log.topics()]
    files = []
    for s in summaries:
        span = s.last_t - s.first_t
        files.append({"path": s.path, "format": s.format, "sonar": s.sonar, "pings": s.pings,
                      "beams_per_ping": sorted(s.beams_per_ping),
                      "ping_rate_hz": round((s.pings - 1) / span, 3) if span > 0 else 0.0,
                      "start_time": s.first_t, "end_time": s.last_t,
                      "extent": {"lon": s.lon_range, "lat": s.lat_range} if np.isfinite(s.lon_range[0]) else None})
    start, end = log.start_time, log.end_time
    return {"path": str(log.path), "format": summaries[0].format, "start_time": start, "end_time": end,
            "duration_s": end - start, "messages": int(sum(t["count"] for t in topics)),
            "pings": sum(f["pings"] for f in files), "sonar": ", ".join(sorted({f["sonar"] for f in files if f["sonar"]})),
            "georef": log.georef.as_dict(), "topics": topics, "files": files, "roles": {}}
