"""Kongsberg EM .all (document 850-160692): XYZ 88 pings with their soundings, P positions, streamed.

Written from the format's public definition: the PyPI package named pyall is an unrelated code analyser, and no
maintained reader of the EM datagrams is on PyPI.
"""

from __future__ import annotations

import calendar
import struct
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from auvpost.io.errors import IngestError
from auvpost.io.hydro.datagrams import datagrams
from auvpost.io.hydro.records import FileSummary, SwathPing

SUFFIX = ".all"
_STX = 0x02
_HEADER = struct.Struct("<IBBHIIHH")  # length, STX, type, EM model, date yyyymmdd, ms since midnight, counter, serial
_XYZ = struct.Struct("<HHfHHfB3x")  # heading 0.01°, sound speed 0.1 m/s, tx depth re water level, N, valid, fs, scanning
_XYZ_BEAM = np.dtype([("z", "<f4"), ("y", "<f4"), ("x", "<f4"), ("window", "<u2"), ("quality", "u1"),
                      ("incidence_adj", "i1"), ("detection", "u1"), ("cleaning", "i1"), ("reflectivity", "<i2")])
_POSITION = struct.Struct("<iiHHHH")  # latitude 1/2e7°, longitude 1/1e7°, quality cm, speed cm/s, course, heading 0.01°
_INVALID_DETECTION = 0x80  # detection information bit 7: the beam holds no valid detection
_ACTIVE_SYSTEM = 0x80  # position system descriptor bit 7: the fix is of the active positioning system
DESCRIPTIONS = {"X": "XYZ 88 depths", "N": "raw range and angle 78", "Y": "seabed image 89", "P": "position",
                "A": "attitude", "n": "network attitude velocity", "U": "sound speed profile", "h": "height",
                "C": "clock", "1": "extra parameters", "I": "installation parameters", "i": "installation (stop)",
                "R": "runtime parameters", "0": "PU id outputs", "G": "surface sound speed", "k": "water column",
                "D": "depth (old)", "f": "raw range and angle (old)", "W": "sound speed profile (used)"}
ROLES = {"X": "sonar", "P": "navigation", "A": "attitude", "n": "attitude", "U": "sound_speed", "G": "sound_speed"}


def _time(date: int, ms: int) -> float:
    year, month, day = date // 10000, date // 100 % 100, date % 100
    return calendar.timegm((year, month, day, 0, 0, 0)) + ms * 1e-3


def _records(path: Path) -> Iterator[tuple[str, int, bytes]]:
    for offset, data in datagrams(path, length_counts_itself=False, min_size=_HEADER.size + 4):
        if data[4] != _STX:
            raise IngestError(f"{path} is not a Kongsberg .all file: no datagram start at byte {offset}",
                              hint="give an EM .all file (or .kmall for the newer format)")
        yield chr(data[5]), offset, data


def _xyz(path: Path, offset: int, data: bytes, placer: _Placer) -> SwathPing | None:
    """One XYZ 88 datagram as a swath ping, placed from the position fixes around it (None: none place it)."""
    _, _, _, model, date, ms, _, _ = _HEADER.unpack_from(data)
    heading, _speed, tx_depth, n, _valid, _fs, _ = _XYZ.unpack_from(data, _HEADER.size)
    start = _HEADER.size + _XYZ.size
    if start + n * _XYZ_BEAM.itemsize > len(data):
        raise IngestError(f"{path}: the XYZ 88 datagram at byte {offset} does not hold its {n} beams",
                          hint="the file is corrupt; re-copy it from the logger")
    t = _time(date, ms)
    position = placer.at(t)
    if position is None:
        return None
    b = np.frombuffer(data, dtype=_XYZ_BEAM, count=n, offset=start)
    valid = (b["detection"] & _INVALID_DETECTION) == 0
    # z is down from the transmit transducer, itself tx_depth below the water level; x, y re the positioning point
    return SwathPing(t=t, lon=position[0], lat=position[1], heading=heading * 0.01, ref_height=-tx_depth,
                     along=b["x"].astype(float), across=b["y"].astype(float), depth=b["z"] + float(tx_depth),
                     valid=valid, intensity=b["reflectivity"] * 0.1, travel_time=np.full(n, np.nan), sonar=f"EM {model}")


def _time_of(data: bytes) -> float:
    date, ms = _HEADER.unpack_from(data)[4:6]
    return _time(date, ms)


def _fix(data: bytes) -> tuple[float, float, float, bool]:
    """(lon, lat, t, active): a P datagram's position and whether it is of the active positioning system."""
    lat, lon, *_ = _POSITION.unpack_from(data, _HEADER.size)
    descriptor = data[_HEADER.size + _POSITION.size]
    return lon / 1e7, lat / 2e7, _time_of(data), bool(descriptor & _ACTIVE_SYSTEM)


class _Placer:
    """The vehicle's position at a ping's time from the active system's last two fixes: linear between them, and
    extrapolated along them at most MAX_EXTRAPOLATION beyond (a vessel holds course and speed that long)."""

    MAX_EXTRAPOLATION = 2.0  # s

    def __init__(self) -> None:
        self.fixes: list[tuple[float, float, float]] = []

    def add(self, lon: float, lat: float, t: float) -> None:
        if not self.fixes or t > self.fixes[-1][2]:
            self.fixes = [*self.fixes[-1:], (lon, lat, t)]

    @property
    def ready(self) -> bool:
        return len(self.fixes) == 2

    def covers(self, t: float) -> bool:
        return self.ready and t <= self.fixes[1][2]

    def at(self, t: float) -> tuple[float, float] | None:
        if not self.ready:
            return None
        (lon0, lat0, t0), (lon1, lat1, t1) = self.fixes
        if t < t0 - self.MAX_EXTRAPOLATION or t > t1 + self.MAX_EXTRAPOLATION:
            return None
        u = (t - t0) / (t1 - t0)
        return lon0 + u * (lon1 - lon0), lat0 + u * (lat1 - lat0)


def pings(path: Path) -> Iterator[SwathPing]:
    """Every XYZ 88 ping of the file that the active positioning system's fixes place, in time order of the
    fixes. The .all format logs fixes as they arrive, often after the pings they bracket, so the pings wait (a
    second or two of them) for the fix after them: the stream holds no more than that."""
    placer, pending = _Placer(), []
    for kind, offset, data in _records(path):
        if kind == "P":
            lon, lat, t, active = _fix(data)
            if not active:
                continue
            placer.add(lon, lat, t)
            waiting = []
            for item in pending:
                if placer.covers(_time_of(item[1])):
                    if (ping := _xyz(path, item[0], item[1], placer)) is not None:
                        yield ping
                else:
                    waiting.append(item)
            pending = waiting
        elif kind == "X":
            pending.append((offset, data))
    for offset, data in pending:
        if (ping := _xyz(path, offset, data, placer)) is not None:
            yield ping


def summary(path: Path) -> FileSummary:
    out = FileSummary(path=str(path), format="Kongsberg .all")
    for kind, offset, data in _records(path):
        out.count(kind, DESCRIPTIONS.get(kind, ""), ROLES.get(kind, "other"))
        if kind == "P":
            lon, lat, _, active = _fix(data)
            if active:
                out.saw_position(lon, lat)
        elif kind == "X":
            _, _, _, model, date, ms, _, _ = _HEADER.unpack_from(data)
            n = _XYZ.unpack_from(data, _HEADER.size)[3]
            out.pings += 1
            t = _time(date, ms)
            out.first_t, out.last_t = min(out.first_t, t), max(out.last_t, t)
            if n not in out.beams_per_ping:
                out.beams_per_ping.append(n)
            out.sonar = out.sonar or f"EM {model}"
    return out
