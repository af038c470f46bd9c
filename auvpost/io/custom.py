"""Driver-specific message types read by declaration (ingest.custom): a topic of any type mapped to a role by
field paths, decoded through the definitions embedded in the log — no ROS installation, no code per driver.

A ``profile`` is one scan line of a mechanical scanning sonar: the head's angle about the sensor frame's z axis
and the intensities of its range bins, from the head out. A ``nav`` topic gives the vehicle's position and
orientation. A ``sidescan`` topic is one side-scan ping: the port and starboard channels' samples and their slant
range. For a type auvpost does not know, ``suggest`` proposes the mapping `auvpost info` prints.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

import numpy as np

from auvpost.errors import ConfigError
from auvpost.io.decode import ReturnDetector, first_returns, stamp
from auvpost.io.errors import IngestError
from auvpost.io.records import NavSample, SidescanPing, SonarPing

_NAME, _BASE, _ARRAY, _SEQUENCE = 2, 1, 3, 4  # rosbags' Nodetype values in a type store's fielddefs
_NUMERIC = {"bool", "int8", "uint8", "int16", "uint16", "int32", "uint32", "int64", "uint64", "float32", "float64",
            "byte", "char"}


class CustomKind(StrEnum):
    PROFILE = "profile"  # a scanning sonar's scan line: a head angle and its bins' intensities
    NAV = "nav"  # the vehicle's pose: a position and an orientation
    SIDESCAN = "sidescan"  # a side-scan ping: port and starboard samples over a slant range


class SampleOrder(StrEnum):
    NADIR_OUT = "nadir_out"  # the first sample nearest the vehicle
    FAR_IN = "far_in"  # the first sample at the far range (as XTF stores the port channel)


class AngleUnit(StrEnum):
    RAD = "rad"
    DEG = "deg"
    GRAD = "grad"  # gradians, 400 a turn (Ping360)


_TURN = {AngleUnit.RAD: 2 * np.pi, AngleUnit.DEG: 360.0, AngleUnit.GRAD: 400.0}


_PATH_OPTIONS = {CustomKind.PROFILE: ("angle", "intensities", "range", "bin_size"),
                 CustomKind.NAV: ("position", "orientation"),
                 CustomKind.SIDESCAN: ("port", "starboard", "range", "bin_size", "sample_interval", "sound_speed",
                                       "altitude", "frequency")}


@dataclass(frozen=True)
class CustomTopic:
    """One declared topic. Field paths are dotted (``pose.position``); a number may stand for a field."""

    topic: str = ""
    kind: CustomKind = CustomKind.PROFILE
    angle: str | None = None  # profile: the head's angle about the sensor's z axis, 0 along x, counter-clockwise
    angle_unit: AngleUnit = AngleUnit.DEG
    intensities: str | None = None  # profile: one value per range bin, from the head out
    range: str | float | None = None  # profile: m, the far edge of the last bin (bins share it evenly)
    bin_size: str | float | None = None  # profile: m per bin (instead of range); bin i spans [i, i + 1] · bin_size
    frame_id: str | None = None  # the sensor's (or the navigation's world) frame; None: header.frame_id
    position: str | None = None  # nav: a field with x, y, z (m, the world frame)
    orientation: str | None = None  # nav: a quaternion field with x, y, z, w (body → world)
    port: str | None = None  # sidescan: the port channel's samples
    starboard: str | None = None  # sidescan: the starboard channel's samples
    port_order: SampleOrder = SampleOrder.NADIR_OUT  # sidescan: how the port samples run (starboard: nadir out)
    sample_interval: str | float | None = None  # sidescan: s per sample (instead of range, bin_size), with sound_speed
    sound_speed: str | float = 1500.0  # sidescan: m/s, for sample_interval (two-way: a sample is c · dt / 2 of range)
    altitude: str | None = None  # sidescan: m above the seabed, where the driver logs it
    frequency: str | float | None = None  # sidescan: kHz, for `auvpost info`

    def paths(self) -> dict[str, str]:
        """The declared options that are field paths, by option name."""
        return {n: v for n in _PATH_OPTIONS[self.kind] if isinstance(v := getattr(self, n), str)}


def fields(fielddefs: dict, msgtype: str, prefix: str = "") -> list[tuple[str, str]]:
    """(dotted path, type) of every leaf field of a type, nested messages expanded (arrays of messages not)."""
    out = []
    for name, (node, spec) in fielddefs[msgtype][1]:
        path = f"{prefix}{name}"
        if node == _NAME:
            out += fields(fielddefs, spec, f"{path}.") if spec in fielddefs else [(path, spec)]
        elif node == _BASE:
            out.append((path, spec[0]))
        else:  # an array or a sequence: (element, length)
            (elem_node, elem), length = spec
            elem_name = elem[0] if elem_node == _BASE else elem
            out.append((path, f"{elem_name}[{length or ''}]"))
    return out


def _field_type(fielddefs: dict, msgtype: str, path: str) -> str | None:
    """The type of a dotted path in a message type (a leaf's or a nested message's), None where it has none."""
    current = msgtype
    for part in path.split("."):
        entry = dict(fielddefs.get(current, ((), ()))[1]).get(part)
        if entry is None:
            return None
        node, spec = entry
        if node == _NAME:
            current = spec
        elif node == _BASE:
            current = spec[0]
        else:
            (elem_node, elem), length = spec
            current = f"{elem[0] if elem_node == _BASE else elem}[{length or ''}]"
    return current


def check(spec: CustomTopic, msgtype: str, fielddefs: dict) -> None:
    """The declaration is complete, and every declared field path exists in the topic's type and is of the kind it
    is used as."""
    need = {CustomKind.PROFILE: ("angle", "intensities"), CustomKind.NAV: ("position", "orientation"),
            CustomKind.SIDESCAN: ("port", "starboard")}[spec.kind]
    missing = [name for name in need if getattr(spec, name) is None]
    if spec.kind is CustomKind.PROFILE and spec.range is None and spec.bin_size is None:
        missing.append("range or bin_size")
    if spec.kind is CustomKind.SIDESCAN and spec.range is None and spec.bin_size is None and spec.sample_interval is None:
        missing.append("range, bin_size or sample_interval")
    if missing:
        raise ConfigError(f"ingest.custom: topic {spec.topic} ({spec.kind.value}) needs {', '.join(missing)}")
    for option, path in spec.paths().items():
        typ = _field_type(fielddefs, msgtype, path)
        if typ is None:
            raise IngestError(f"ingest.custom: topic {spec.topic} ({msgtype}) has no field '{path}' (its {option})",
                              hint=f"its fields are: {', '.join(p for p, _ in fields(fielddefs, msgtype))}")
        scalar = typ in _NUMERIC
        array = typ.endswith("]") and typ.split("[")[0] in _NUMERIC
        wanted = {"intensities": array, "port": array, "starboard": array,
                  "position": not scalar and not typ.endswith("]"),
                  "orientation": not scalar and not typ.endswith("]")}.get(option, scalar)
        if not wanted:
            raise IngestError(f"ingest.custom: topic {spec.topic}: field '{path}' is {typ}, which cannot be its {option}",
                              hint="intensities, port and starboard need a numeric array, the other options a "
                                   "number, position and orientation a message with x, y, z (, w)")


def value_at(msg: object, path: str) -> object:
    """The value of a dotted field path in a deserialised message."""
    for part in path.split("."):
        msg = getattr(msg, part)
    return msg


def number(msg: object, value: str | float) -> float:
    """A declared option's value: its field's, or the number itself."""
    return float(value_at(msg, value)) if isinstance(value, str) else float(value)


def profile(msg: object, spec: CustomTopic, detector: ReturnDetector, *, max_range: float) -> SonarPing:
    """One declared scan line → a one-beam SonarPing: the beam along the head's angle in the sensor's x–y plane,
    its range the first return along the bins (first_returns); +inf where it has none."""
    inten = np.asarray(value_at(msg, spec.intensities), float).ravel()
    n = inten.size
    if n == 0:
        raise ValueError(f"a scan line with no bins (field '{spec.intensities}' is empty)")
    if not np.isfinite(inten).all():
        raise ValueError(f"a scan line with NaN or infinite intensities (field '{spec.intensities}')")
    turn = _TURN[spec.angle_unit]
    angle = number(msg, spec.angle)
    if not (np.isfinite(angle) and -turn <= angle <= turn):
        raise ValueError(f"head angle {angle} {spec.angle_unit.value} (field '{spec.angle}') is out of range "
                         f"(±{turn:g} {spec.angle_unit.value}); check ingest.custom's angle_unit")
    size = number(msg, spec.bin_size) if spec.bin_size is not None else number(msg, spec.range) / n
    if not (np.isfinite(size) and size > 0):
        raise ValueError(f"a scan line with bins of {size} m (from '{spec.bin_size or spec.range}')")
    bins = (np.arange(n) + 0.5) * size
    r, i = first_returns(inten[None, :], bins, detector)
    a = angle * (2 * np.pi / turn)
    ranges = np.where(np.isfinite(r) & (r > max_range), np.nan, r)
    return SonarPing(t=stamp(msg), frame_id=spec.frame_id or msg.header.frame_id,
                     directions=np.array([[np.cos(a), np.sin(a), 0.0]]), ranges=ranges, intensities=i,
                     valid=np.isfinite(ranges), angles=np.array([a]), time_offsets=np.zeros(1),
                     max_range=float(min(max_range, n * size)), profiles=True)


def _samples(msg: object, path: str, side: str) -> np.ndarray:
    values = np.asarray(value_at(msg, path), np.float32).ravel()
    if values.size == 0:
        raise ValueError(f"a side-scan ping with no samples on its {side} channel (field '{path}')")
    if not np.isfinite(values).all():
        raise ValueError(f"a side-scan ping with NaN or infinite samples on its {side} channel (field '{path}')")
    return values


def sidescan(msg: object, spec: CustomTopic, index: int) -> SidescanPing:
    """One declared side-scan ping → a SidescanPing, both channels from nadir out; its fix, heading and depth NaN
    (the log's navigation places it), its altitude the declared field's, else NaN."""
    port = _samples(msg, spec.port, "port")
    starboard = _samples(msg, spec.starboard, "starboard")
    if spec.port_order is SampleOrder.FAR_IN:
        port = port[::-1].copy()
    c = number(msg, spec.sound_speed)
    reaches = []
    for n in (len(port), len(starboard)):
        if spec.range is not None:
            reach = number(msg, spec.range)
        elif spec.bin_size is not None:
            reach = number(msg, spec.bin_size) * n
        else:
            reach = number(msg, spec.sample_interval) * c / 2 * n
        if not (np.isfinite(reach) and reach > 0):
            raise ValueError(f"a side-scan ping whose slant range is {reach} m "
                             f"(from '{spec.range or spec.bin_size or spec.sample_interval}')")
        reaches.append(float(reach))
    altitude = number(msg, spec.altitude) if spec.altitude is not None else float("nan")
    nan = float("nan")
    return SidescanPing(index, stamp(msg), nan, nan, nan, altitude, nan, c, port, starboard, *reaches)


def navigation(msg: object, spec: CustomTopic) -> NavSample:
    """One declared navigation message → a NavSample (no covariance)."""
    p, q = value_at(msg, spec.position), value_at(msg, spec.orientation)
    quat = np.array([q.x, q.y, q.z, q.w], float)
    norm = np.linalg.norm(quat)
    if not (np.isfinite(norm) and norm > 0):
        raise ValueError(f"orientation '{spec.orientation}' is not a quaternion ({quat})")
    return NavSample(stamp(msg), np.array([p.x, p.y, p.z], float), quat / norm, None,
                     spec.frame_id or msg.header.frame_id)


_ANGLE_WORDS = ("angle", "bearing", "azimuth")
_RANGE_WORDS = ("range",)
_BIN_WORDS = ("bin_size", "resolution", "step_size", "sample_size")


def suggest(topic: str, leaves: list[tuple[str, str]]) -> dict | None:
    """The ingest.custom entry a type's fields suggest (port and starboard arrays: a side-scan; an angle and a
    numeric array: a profile; a position and an orientation: nav), or None."""
    def first(pred) -> str | None:
        return next((p for p, t in leaves if pred(p.rsplit(".", 1)[-1].lower(), t)), None)

    port = first(lambda n, t: t.endswith("]") and t.split("[")[0] in _NUMERIC and "port" in n)
    starboard = first(lambda n, t: t.endswith("]") and t.split("[")[0] in _NUMERIC and ("starboard" in n or "stbd" in n))
    if port and starboard:
        entry = {"topic": topic, "kind": "sidescan", "port": port, "starboard": starboard}
        rng = first(lambda n, t: t in _NUMERIC and any(w in n for w in _RANGE_WORDS))
        speed = first(lambda n, t: t in _NUMERIC and "sound" in n)
        entry["range"] = rng
        if speed:
            entry["sound_speed"] = speed
        return entry
    angle = first(lambda n, t: t in _NUMERIC and any(w in n for w in _ANGLE_WORDS))
    data = first(lambda n, t: t.endswith("]") and t.split("[")[0] in _NUMERIC)
    if angle and data:
        unit = next((u for u in (AngleUnit.GRAD, AngleUnit.RAD, AngleUnit.DEG) if u.value in angle.lower()), AngleUnit.DEG)
        entry = {"topic": topic, "kind": "profile", "angle": angle, "angle_unit": unit.value, "intensities": data}
        size = first(lambda n, t: t in _NUMERIC and any(w in n for w in _BIN_WORDS))
        rng = first(lambda n, t: t in _NUMERIC and any(w in n for w in _RANGE_WORDS) and "angle" not in n)
        if size:
            entry["bin_size"] = size
        elif rng:
            entry["range"] = rng
        else:
            entry["bin_size"] = None
        return entry
    position = next((p[: -len(".x")] for p, t in leaves if p.endswith(".x") and f"{p[:-2]}.z" in dict(leaves)
                     and "position" in p.lower()), None)
    orientation = next((p[: -len(".w")] for p, t in leaves if p.endswith(".w") and f"{p[:-2]}.x" in dict(leaves)), None)
    if position and orientation:
        return {"topic": topic, "kind": "nav", "position": position, "orientation": orientation}
    return None
