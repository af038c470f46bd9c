"""Side-scan sonar in Triton's XTF: the file header's channels and the sonar pings with the navigation they carry,
streamed one ping at a time. Read with pyxtf (MIT, maintained, a generator over the packets: no file is loaded
whole); its packet index is never written beside the input."""

from __future__ import annotations

import calendar
import warnings
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from auvpost.io.errors import IngestError
from auvpost.io.records import SidescanPing

XTF_SUFFIX = ".xtf"
_SONAR = 0  # XTFHeaderType.sonar: side-scan and sub-bottom pings
_NAVIGATION = (42, 107)  # navigation, pos_raw_navigation
_PORT, _STARBOARD = 1, 2  # ChanInfo.TypeOfChannel
NAV_UNITS_DEGREES = 3  # XTFFileHeader.NavUnits: SensorX / SensorY are longitude / latitude


@dataclass(frozen=True)
class XtfChannel:
    name: str
    side: str  # "port" | "starboard"
    frequency_khz: float
    bytes_per_sample: int


class XtfFile:
    """An open XTF file: its channels, and its pings streamed (`pings()`), as a context manager."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        if not self.path.is_file():
            raise IngestError(f"{self.path} does not exist", hint="give an .xtf file")
        self.geographic = False
        self.sonar_name = ""
        self.channels: list[XtfChannel] = []

    def __enter__(self) -> XtfFile:
        packets = self._packets(types=[_SONAR])
        header = next(packets, None)
        packets.close()  # the file header is all this needs: the file closes
        if header is None:
            raise IngestError(f"{self.path} is empty", hint="re-copy it from the vehicle")
        self.geographic = int(header.NavUnits) == NAV_UNITS_DEGREES
        self.sonar_name = header.SonarName.decode("ascii", "replace").strip("\0 ")
        for info in header.ChanInfo[: header.NumberOfSonarChannels]:
            side = {_PORT: "port", _STARBOARD: "starboard"}.get(int(info.TypeOfChannel))
            if side is not None:
                self.channels.append(XtfChannel(info.ChannelName.decode("ascii", "replace").strip("\0 "), side,
                                                float(info.Frequency), int(info.BytesPerSample)))
        if {c.side for c in self.channels} != {"port", "starboard"}:
            raise IngestError(f"{self.path} has no port and starboard side-scan channels "
                              f"({', '.join(c.name for c in self.channels) or 'none'})",
                              hint="a side-scan XTF holds a port and a starboard channel")
        return self

    def __exit__(self, *exc: object) -> None:
        return None

    def _packets(self, types: list[int] | None = None) -> Iterator[object]:
        """The file header, then its packets (of the given types), as pyxtf reads them; damage is one IngestError."""
        import pyxtf

        kinds = [pyxtf.XTFHeaderType(t) for t in types] if types else None
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # pyxtf warns on every packet type it has no class for
                yield from pyxtf.xtf_read_gen(str(self.path), types=kinds)
        except (RuntimeError, ValueError, OSError, EOFError) as err:
            raise IngestError(f"{self.path} is truncated or damaged: {err}",
                              hint="re-copy it from the vehicle; the pings before the damage are not used") from None

    def packet_counts(self) -> dict[int, int]:
        """Packets per XTF header type, over the whole file."""
        counts: dict[int, int] = {}
        for packet in self._packets():
            if hasattr(packet, "HeaderType"):
                counts[int(packet.HeaderType)] = counts.get(int(packet.HeaderType), 0) + 1
        return counts

    def pings(self) -> Iterator[SidescanPing]:
        """Every side-scan ping, in file order."""
        packets = self._packets(types=[_SONAR])
        next(packets)  # the file header
        side_of = {i: c.side for i, c in enumerate(self.channels)}
        for index, p in enumerate(packets):
            data: dict[str, tuple[np.ndarray, float]] = {}
            for k, chan in enumerate(p.ping_chan_headers):
                side = side_of.get(int(chan.ChannelNumber))
                if side is None:
                    continue
                samples = np.asarray(p.data[k], np.float32)
                if samples.size == 0 or int(chan.NumSamples) == 0:
                    raise IngestError(f"{self.path}: ping {index} has no samples on its {side} channel",
                                      hint="the file is damaged; re-copy it from the vehicle")
                data[side] = (samples[::-1].copy() if side == "port" else samples, float(chan.SlantRange))
            if set(data) != {"port", "starboard"}:
                raise IngestError(f"{self.path}: ping {index} lacks its {'port' if 'port' not in data else 'starboard'} channel",
                                  hint="the file is damaged; re-copy it from the vehicle")
            x, y = float(p.SensorXcoordinate), float(p.SensorYcoordinate)
            if x == 0.0 and y == 0.0:  # loggers write zeros before the first fix
                x = y = float("nan")
            altitude = float(p.SensorPrimaryAltitude)
            yield SidescanPing(
                index=index, t=_utc(p), x=x, y=y, heading=float(p.SensorHeading),
                altitude=altitude if altitude > 0 else float("nan"), depth=float(p.SensorDepth),
                sound_speed=2.0 * float(p.SoundVelocity),  # XTF logs half the sound speed (two-way)
                port=data["port"][0], starboard=data["starboard"][0],
                port_range=data["port"][1], starboard_range=data["starboard"][1],
            )


def _utc(p: object) -> float:
    return calendar.timegm((int(p.Year), int(p.Month), int(p.Day), int(p.Hour), int(p.Minute), int(p.Second))) \
        + int(p.HSeconds) / 100.0


def xtf_info(path: Path) -> dict:
    """What `auvpost info` prints of an XTF file: channels, pings, samples, ranges, the fixes' extent; its packet
    types as `topics` (role sonar for pings, navigation for navigation packets), as for a ROS log."""
    with XtfFile(path) as xtf:
        counts = xtf.packet_counts()
        first = last = None
        samples: set[int] = set()
        ranges: set[float] = set()
        lo, hi = np.full(2, np.inf), np.full(2, -np.inf)
        fixes = 0
        for ping in xtf.pings():
            first = first if first is not None else ping.t
            last = ping.t
            samples |= {len(ping.port), len(ping.starboard)}
            ranges |= {round(ping.port_range, 3), round(ping.starboard_range, 3)}
            if np.isfinite(ping.x):
                fixes += 1
                lo, hi = np.minimum(lo, [ping.x, ping.y]), np.maximum(hi, [ping.x, ping.y])
        n = counts.get(_SONAR, 0)
        duration = (last - first) if first is not None else 0.0
        topics = []
        for kind, count in sorted(counts.items()):
            role = "sonar" if kind == _SONAR else "navigation" if kind in _NAVIGATION else "other"
            topics.append({"topic": f"xtf/{_type_name(kind)}", "type": f"xtf/{kind}", "count": count,
                           "rate_hz": round((count - 1) / duration, 3) if duration > 0 else 0.0, "role": role})
        return {
            "path": str(xtf.path), "format": "xtf", "sonar": xtf.sonar_name, "start_time": first, "end_time": last,
            "duration_s": duration, "messages": int(sum(counts.values())), "pings": n,
            "channels": [{"name": c.name, "side": c.side, "frequency_khz": c.frequency_khz,
                          "bytes_per_sample": c.bytes_per_sample} for c in xtf.channels],
            "samples_per_ping": sorted(samples), "slant_ranges_m": sorted(ranges),
            "ping_rate_hz": round((n - 1) / duration, 3) if duration > 0 else 0.0,
            "fixes": fixes, "coordinates": "lon/lat (deg)" if xtf.geographic else "x/y (m)",
            "extent": None if fixes == 0 else {"min": lo.round(7).tolist(), "max": hi.round(7).tolist()},
            "topics": topics, "roles": {},
        }


def _type_name(kind: int) -> str:
    import pyxtf

    try:
        return pyxtf.XTFHeaderType(kind).name
    except ValueError:
        return f"type_{kind}"


class XtfWriter:
    """Writes a side-scan line as XTF (a port and a starboard channel of 16-bit samples, positions in lon / lat),
    under a temporary name renamed on a clean close: what the simulator logs, as a survey payload would."""

    def __init__(self, path: Path, *, sonar_name: str = "auvpost-sim", frequency_khz: float = 600.0) -> None:
        self.path = Path(path)
        self.frequency = frequency_khz
        self._tmp = self.path.with_name(f".{self.path.name}.partial")
        self._file = None
        self._sonar_name = sonar_name
        self._count = 0

    def __enter__(self) -> XtfWriter:
        import pyxtf

        header = pyxtf.XTFFileHeader()
        header.SonarName = self._sonar_name.encode()[:15]
        header.NavUnits = NAV_UNITS_DEGREES
        header.NumberOfSonarChannels = 2
        for k, (kind, name) in enumerate(((_PORT, b"PORT"), (_STARBOARD, b"STARBOARD"))):
            info = header.ChanInfo[k]
            info.TypeOfChannel, info.SubChannelNumber, info.BytesPerSample = kind, k, 2
            info.ChannelName, info.Frequency, info.SampleFormat = name, self.frequency, 3  # 3: uint16
        self._file = self._tmp.open("wb")
        self._file.write(bytes(header))
        return self

    def write(self, ping: SidescanPing) -> None:
        import pyxtf

        p = pyxtf.XTFPingHeader()
        stamp = np.datetime64(int(round(ping.t * 1e6)), "us").astype(object)
        p.Year, p.Month, p.Day, p.Hour, p.Minute, p.Second = (stamp.year, stamp.month, stamp.day, stamp.hour,
                                                             stamp.minute, stamp.second)
        p.HSeconds = stamp.microsecond // 10_000
        p.PingNumber, p.NumChansToFollow = self._count, 2
        p.SensorXcoordinate = p.ShipXcoordinate = ping.x
        p.SensorYcoordinate = p.ShipYcoordinate = ping.y
        p.SensorHeading, p.SensorDepth = ping.heading, ping.depth
        p.SensorPrimaryAltitude = ping.altitude if np.isfinite(ping.altitude) else 0.0
        p.SoundVelocity = ping.sound_speed / 2.0
        parts = []
        for k, (samples, slant) in enumerate(((ping.port[::-1], ping.port_range), (ping.starboard, ping.starboard_range))):
            chan = pyxtf.XTFPingChanHeader()
            chan.ChannelNumber, chan.SlantRange, chan.NumSamples = k, slant, len(samples)
            chan.TimeDuration = 2.0 * slant / ping.sound_speed
            chan.Frequency = int(self.frequency)
            parts += [bytes(chan), np.clip(np.round(samples), 0, 65535).astype("<u2").tobytes()]
        p.NumBytesThisRecord = 256 + sum(len(b) for b in parts)
        self._file.write(bytes(p) + b"".join(parts))
        self._count += 1

    def __exit__(self, exc_type: object, *rest: object) -> None:
        self._file.close()
        if exc_type is None:
            self._tmp.replace(self.path)
        else:
            self._tmp.unlink(missing_ok=True)
