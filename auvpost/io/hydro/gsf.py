"""GSF, the Generic Sensor Format (NOAA / Leidos, v03.x): swath bathymetry pings and attitude, streamed.

Read and written with gsfpy (UKHO, MIT): ctypes bindings to the format's reference C library, libgsf (bundled,
LGPL), reading one record at a time; the library itself applies each array's scale factors and versions. gsfpy
2.0 names the ping's first two coordinates the other way round from gsf.h (latitude, then longitude), so they
are read here in gsf.h's order.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np

from auvpost.io.errors import IngestError
from auvpost.io.hydro.records import FileSummary, SwathPing

SUFFIX = ".gsf"
_END_OF_FILE = -23  # GSF_READ_TO_END_OF_FILE
_IGNORE_BEAM = 0x01  # beam_flags bit 0: the beam was rejected
_IGNORE_PING = 0x0001  # ping_flags
NAMES = {1: ("HEADER", "file header", "other"), 2: ("SWATH_BATHYMETRY_PING", "multibeam ping", "sonar"),
         3: ("SOUND_VELOCITY_PROFILE", "sound speed profile", "sound_speed"),
         4: ("PROCESSING_PARAMETERS", "processing parameters", "other"),
         5: ("SENSOR_PARAMETERS", "sensor parameters", "other"), 6: ("COMMENT", "comment", "other"),
         7: ("HISTORY", "processing history", "other"), 8: ("NAVIGATION_ERROR", "navigation error", "other"),
         9: ("SWATH_BATHY_SUMMARY", "survey summary", "other"), 10: ("SINGLE_BEAM_PING", "single-beam ping", "other"),
         11: ("HV_NAVIGATION_ERROR", "navigation error", "other"), 12: ("ATTITUDE", "attitude", "attitude")}
SENSORS = {131: "EM 302", 132: "EM 710", 133: "EM 3002", 134: "EM 122", 135: "EM 2040", 137: "EM 12", 138: "EM 124",
           139: "EM 712", 140: "EM 304", 149: "Reson 7125", 150: "Reson T50", 151: "Reson T20", 153: "Kongsberg KMALL"}


def _gsf():
    import gsfpy3_09

    return gsfpy3_09


def _records(path: Path) -> Iterator[tuple[int, object]]:
    """(record id, gsfRecords) for every record of the file; gsfRecords is reused by libgsf between reads."""
    gsf = _gsf()
    try:
        f = gsf.open_gsf(path)
    except gsf.GsfException as err:
        raise IngestError(f"{path} is not a readable GSF file: {err.error_message}",
                          hint="give a GSF file (v02 or v03)") from None
    try:
        while True:
            try:
                data_id, records = f.read()
            except gsf.GsfException as err:
                if err.error_code == _END_OF_FILE:
                    return
                raise IngestError(f"{path} is damaged after its last readable record: {err.error_message}",
                                  hint="the file may be truncated; re-copy it from the survey store") from None
            yield int(data_id.recordID), records
    finally:
        f.close()


def _array(pointer, n: int, *, fill: float = np.nan) -> np.ndarray:
    if not pointer:
        return np.full(n, fill)
    return np.ctypeslib.as_array(pointer, shape=(n,)).astype(float)


def _ping(record) -> SwathPing:
    p = record.mb_ping
    n = int(p.number_beams)
    corrector = float(p.depth_corrector)
    # gsf.h: latitude first, then longitude; gsfpy names them the other way round
    lat, lon = float(p.longitude), float(p.latitude)
    depth = _array(p.depth, n)
    flags = np.ctypeslib.as_array(p.beam_flags, shape=(n,)) if p.beam_flags else np.zeros(n, np.uint8)
    valid = ((flags & _IGNORE_BEAM) == 0) & np.isfinite(depth) & (depth != 0.0) & (not p.ping_flags & _IGNORE_PING)
    intensity = _array(p.mr_amplitude if p.mr_amplitude else p.mc_amplitude, n)
    return SwathPing(t=p.ping_time.tv_sec + p.ping_time.tv_nsec * 1e-9, lon=lon, lat=lat, heading=float(p.heading),
                     ref_height=0.0 if abs(corrector - _NULL_DEPTH_CORRECTOR) < 1e-6 else -corrector, along=_array(p.along_track, n, fill=0.0), across=_array(p.across_track, n),
                     depth=depth, valid=valid, intensity=intensity, travel_time=_array(p.travel_time, n),
                     sonar=SENSORS.get(int(p.sensor_id), f"GSF sensor {int(p.sensor_id)}"))


def pings(path: Path) -> Iterator[SwathPing]:
    """Every swath bathymetry ping of the file, in file order. Depths are GSF's: below the water level, or the
    vertical datum where the file was tide-corrected."""
    for rid, records in _records(path):
        if rid == 2:
            yield _ping(records)


def summary(path: Path) -> FileSummary:
    out = FileSummary(path=str(path), format="GSF")
    for rid, records in _records(path):
        name, description, role = NAMES.get(rid, (f"RECORD_{rid}", "", "other"))
        out.count(name, description, role)
        if rid == 2:
            out.saw_ping(_ping(records))
    return out


_NULL_DEPTH_CORRECTOR = 99.99  # GSF's "not set"
POSITION_STEP_DEG = 1e-7  # a ping's latitude and longitude are stored to this step (about 1 cm)
HEADING_STEP_DEG = 0.01
_FOUR_BYTES = b"\x40"  # GSF_FIELD_SIZE_FOUR: the array's values stored in 4 bytes
_SCALED = {1: ("depth", 1e-4), 2: ("across_track", 1e-4), 3: ("along_track", 1e-4), 4: ("travel_time", 1e-7)}
_FLAG_REJECTED = 1


class GsfWriter:
    """Swath pings into a new GSF file (v03.09, through libgsf), written under a temporary name and renamed on
    close, so a crash leaves no half file. Depths, across and along distances are kept to 0.1 mm (4-byte fields:
    ±200 km); a writer that wants its soundings kept to that should state them relative to the ping's position and heading
    rounded to POSITION_STEP_DEG and HEADING_STEP_DEG, as the file stores those."""

    def __init__(self, path: Path, *, sensor_id: int = 0) -> None:
        self.path = Path(path)
        self.sensor_id = sensor_id
        self._file = None
        self._tmp = self.path.with_name(f".{self.path.name}.partial")

    def __enter__(self) -> GsfWriter:
        gsf = _gsf()
        self._file = gsf.open_gsf(self._tmp, gsf.enums.FileMode.GSF_CREATE)
        return self

    def write(self, ping: SwathPing) -> None:
        """One ping; its reference point's depth below the water level (−ref_height) is GSF's depth corrector."""
        from ctypes import byref, c_double, c_ubyte

        gsf = _gsf()
        n = ping.beam_count
        records = gsf.gsfRecords.c_gsfRecords()
        p = records.mb_ping
        p.ping_time.tv_sec = int(np.floor(ping.t))
        p.ping_time.tv_nsec = int(round((ping.t - np.floor(ping.t)) * 1e9))
        p.longitude, p.latitude = ping.lat, ping.lon  # gsf.h's order (see the module)
        p.number_beams, p.center_beam = n, n // 2
        p.heading = ping.heading % 360.0
        p.depth_corrector = -ping.ref_height
        p.sensor_id = self.sensor_id
        arrays = {"depth": np.where(ping.valid, ping.depth, 0.0), "across_track": np.nan_to_num(ping.across),
                  "along_track": np.nan_to_num(ping.along), "travel_time": np.nan_to_num(ping.travel_time)}
        keep = []
        for subrecord, (name, precision) in _SCALED.items():
            values = (c_double * n)(*arrays[name])
            keep.append(values)
            setattr(p, name, values)
            gsf.bindings.gsfLoadScaleFactor(byref(p.scaleFactors), subrecord, _FOUR_BYTES, precision, 0)
        flags = (c_ubyte * n)(*np.where(ping.valid, 0, _FLAG_REJECTED).astype(int))
        keep.append(flags)
        p.beam_flags = flags
        self._file.write(records, gsf.enums.RecordType.GSF_RECORD_SWATH_BATHYMETRY_PING)

    def __exit__(self, exc_type, *exc: object) -> None:
        self._file.close()
        if exc_type is None:
            self._tmp.replace(self.path)
        else:
            self._tmp.unlink(missing_ok=True)
