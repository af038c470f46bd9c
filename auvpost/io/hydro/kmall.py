"""Kongsberg EM .kmall (document 410224): #MRZ pings with their soundings, #SPO positions, streamed.

Written from the format's public definition rather than taken from pykmall (BSD-2, maintained): pykmall imports
pandas and scipy at load, prints while scanning for datagrams, and decodes soundings one struct at a time; here a
ping's soundings are one numpy view of the datagram's bytes.
"""

from __future__ import annotations

import struct
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from auvpost.io.errors import IngestError
from auvpost.io.hydro.datagrams import datagrams
from auvpost.io.hydro.records import FileSummary, SwathPing

SUFFIX = ".kmall"
_HEADER = struct.Struct("<I4sBBHII")  # numBytesDgm, dgmType, dgmVersion, systemID, echoSounderID, time s, ns
_PING_INFO = struct.Struct("<2Hf6BH11f2h2BHI3f2Hf2H6f4B")  # up to the position (fields named in _ping_info)
_POSITION = struct.Struct("<2df")  # latitude, longitude (deg), ellipsoid height of the reference point
_RX_INFO = struct.Struct("<4H4f4H")
_SPO_DATA = struct.Struct("<IIfdd")  # sensor time s, ns, fix quality, corrected latitude, longitude
_SOUNDING = np.dtype([
    ("index", "<u2"), ("sector", "u1"), ("detection_type", "u1"), ("detection_method", "u1"),
    ("rejection1", "u1"), ("rejection2", "u1"), ("post_processing", "u1"), ("detection_class", "u1"),
    ("confidence", "u1"), ("padding", "<u2"), ("range_factor", "<f4"), ("quality", "<f4"),
    ("uncertainty_vertical", "<f4"), ("uncertainty_horizontal", "<f4"), ("window", "<f4"), ("echo_length", "<f4"),
    ("wc_beam", "<u2"), ("wc_range", "<u2"), ("wc_angle", "<f4"), ("absorption", "<f4"), ("reflectivity1", "<f4"),
    ("reflectivity2", "<f4"), ("rx_sensitivity", "<f4"), ("source_level", "<f4"), ("bs_calibration", "<f4"),
    ("tvg", "<f4"), ("angle_re_rx", "<f4"), ("angle_correction", "<f4"), ("twtt", "<f4"), ("twtt_correction", "<f4"),
    ("delta_lat", "<f4"), ("delta_lon", "<f4"), ("z", "<f4"), ("y", "<f4"), ("x", "<f4"), ("incidence_adj", "<f4"),
    ("cleaning", "<u2"), ("si_start", "<u2"), ("si_centre", "<u2"), ("si_count", "<u2"),
])
_REJECTED = 2  # detectionType: 0 normal, 1 extra detection, 2 rejected
_NO_DETECTION = 0  # detectionMethod
DESCRIPTIONS = {"#MRZ": "multibeam raw range and depth", "#SPO": "position", "#CPO": "compatibility position",
                "#SKM": "attitude (KM binary)", "#SVP": "sound speed profile", "#SVT": "sound speed at the transducer",
                "#IIP": "installation parameters", "#IOP": "runtime parameters", "#SCL": "clock", "#SPE": "depth sensor",
                "#SDE": "depth", "#SHI": "height", "#MWC": "water column", "#CHE": "heave (compatibility)"}
ROLES = {"#MRZ": "sonar", "#SPO": "navigation", "#CPO": "navigation", "#SKM": "attitude", "#SVP": "sound_speed",
         "#SVT": "sound_speed"}


def _records(path: Path) -> Iterator[tuple[str, int, bytes]]:
    for offset, data in datagrams(path, length_counts_itself=True, min_size=_HEADER.size + 4):
        kind = data[4:8]
        if kind[:1] != b"#":
            raise IngestError(f"{path} is not a .kmall file: no datagram type at byte {offset}",
                              hint="give a Kongsberg .kmall file (or .all for the older EM datagram format)")
        yield kind.decode("ascii", "replace"), offset, data


def _mrz(path: Path, offset: int, data: bytes) -> SwathPing:
    """One #MRZ datagram as a swath ping."""
    _, _, version, _, sounder, sec, nsec = _HEADER.unpack_from(data)
    num_dgms = struct.unpack_from("<H", data, _HEADER.size)[0]
    if num_dgms != 1:
        raise IngestError(f"{path}: the #MRZ at byte {offset} is split over {num_dgms} datagrams, which auvpost does not join",
                          hint="export the file again from SIS/K-Controller, which writes each ping whole")
    cmn = _HEADER.size + 4
    info = cmn + struct.unpack_from("<H", data, cmn)[0]
    fields = _PING_INFO.unpack_from(data, info)
    sectors, sector_bytes, heading, water_level = fields[33], fields[34], fields[35], fields[38]
    lat, lon, _ = _POSITION.unpack_from(data, info + _PING_INFO.size)
    rx = info + fields[0] + sectors * sector_bytes
    rx_size, n_main, _, per_sounding, *_rest = _RX_INFO.unpack_from(data, rx)
    n_extra, classes, class_bytes = _rest[-3], _rest[-2], _rest[-1]
    start = rx + rx_size + classes * class_bytes
    if per_sounding < _SOUNDING.itemsize or start + (n_main + n_extra) * per_sounding > len(data) - 4:
        raise IngestError(f"{path}: the #MRZ at byte {offset} (version {version}) does not hold its {n_main} soundings",
                          hint="the file is corrupt or of a datagram version auvpost does not read")
    dtype = np.dtype({"names": _SOUNDING.names, "formats": [_SOUNDING.fields[n][0] for n in _SOUNDING.names],
                      "offsets": [_SOUNDING.fields[n][1] for n in _SOUNDING.names], "itemsize": per_sounding})
    s = np.frombuffer(data, dtype=dtype, count=n_main, offset=start)
    valid = (s["detection_type"] != _REJECTED) & (s["detection_method"] != _NO_DETECTION)
    # z is down from the reference point, the water level `water_level` below it: depth = z − water_level
    return SwathPing(t=sec + nsec * 1e-9, lon=lon, lat=lat, heading=heading, ref_height=water_level,
                     along=s["x"].astype(float), across=s["y"].astype(float), depth=s["z"] - float(water_level),
                     valid=valid, intensity=s["reflectivity1"].astype(float), travel_time=s["twtt"].astype(float),
                     sonar=f"EM {sounder}",
                     geographic=np.stack([lon + s["delta_lon"].astype(float), lat + s["delta_lat"].astype(float)], axis=1))


def pings(path: Path) -> Iterator[SwathPing]:
    """Every #MRZ of the file, in file order."""
    for kind, offset, data in _records(path):
        if kind == "#MRZ":
            yield _mrz(path, offset, data)


def summary(path: Path) -> FileSummary:
    """Record counts, beams per ping, times and the position extent, as the file's own datagrams state them."""
    out = FileSummary(path=str(path), format="Kongsberg .kmall")
    for kind, offset, data in _records(path):
        out.count(kind, DESCRIPTIONS.get(kind, ""), ROLES.get(kind, "other"))
        if kind == "#MRZ":
            out.saw_ping(_mrz(path, offset, data))
        elif kind == "#SPO":
            cmn = _HEADER.size
            _, _, _, lat, lon = _SPO_DATA.unpack_from(data, cmn + struct.unpack_from("<H", data, cmn)[0])
            out.saw_position(lon, lat)
    return out
