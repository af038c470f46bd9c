"""What is in a dive log: topics, types, counts, rates, roles, the timing health of each role, and a declared
side-scan's channels."""

from __future__ import annotations

import struct

import numpy as np

from auvpost.io import custom
from auvpost.io.bag import malformed
from auvpost.io.decode import TF_TYPE
from auvpost.io.msgs import typestore
from auvpost.io.records import Role

SAMPLED = 1000  # messages of a driver's own type deserialised to see the range of its suggested angle


def _raw_stamp(raw: bytes, is_ros2: bool) -> float:
    """Header stamp straight from the serialised bytes: sec and nanosec sit at bytes 4 and 8 in both ROS 1
    (after the uint32 seq) and CDR (after the 4-byte encapsulation header)."""
    endian = "<" if (not is_ros2 or raw[1] == 1) else ">"
    sec, nsec = struct.unpack_from(endian + "iI", raw, 4)
    return sec + nsec * 1e-9


class _Running:
    """Streaming statistics of one topic: count, record-time span, stamp offsets, largest stamp gap,
    backward steps; constant memory however long the log."""

    __slots__ = ("count", "first_rec", "last_rec", "n", "mean", "m2", "lo", "hi", "last_stamp", "max_gap", "backwards")

    def __init__(self) -> None:
        self.count, self.n = 0, 0
        self.first_rec = self.last_rec = 0.0
        self.mean = self.m2 = 0.0
        self.lo, self.hi = float("inf"), float("-inf")
        self.last_stamp: float | None = None
        self.max_gap, self.backwards = 0.0, 0

    def record(self, rec: float) -> None:
        if self.count == 0:
            self.first_rec = rec
        self.last_rec = rec
        self.count += 1

    def stamp(self, rec: float, stamp: float) -> None:
        offset = rec - stamp
        self.n += 1
        delta = offset - self.mean
        self.mean += delta / self.n
        self.m2 += delta * (offset - self.mean)
        self.lo, self.hi = min(self.lo, offset), max(self.hi, offset)
        if self.last_stamp is not None:
            gap = stamp - self.last_stamp
            self.max_gap = max(self.max_gap, gap)
            self.backwards += gap < 0
        self.last_stamp = stamp


def _foreign(topic: str, msgtype: str, fielddefs: dict) -> dict:
    """A driver's own type, known only from the log's definition: its fields and the ingest.custom entry they
    suggest."""
    leaves = custom.fields(fielddefs, msgtype)
    entry: dict = {"fields": [{"path": p, "type": t} for p, t in leaves], "_seen": 0}
    suggested = custom.suggest(topic, leaves)
    if suggested is not None:
        entry["suggested"] = suggested
    return entry


def _observe(entry: dict, msg: object) -> None:
    """Track the span of a suggested profile's angle field (its unit follows from the span)."""
    entry["_seen"] += 1
    path = entry["suggested"].get("angle")
    if path is None:
        return
    value = custom.value_at(msg, path)
    lo, hi = entry.get("_angles", (float("inf"), float("-inf")))
    entry["_angles"] = (min(lo, float(value)), max(hi, float(value)))


def _angle_unit(span: tuple[float, float]) -> custom.AngleUnit:
    """The unit an angle's observed span implies: beyond 360 only gradians, beyond 2π degrees, else radians."""
    extent = max(abs(span[0]), abs(span[1]))
    if extent > 360.0:
        return custom.AngleUnit.GRAD
    return custom.AngleUnit.DEG if extent > 2 * np.pi + 1e-6 else custom.AngleUnit.RAD


class _SidescanSeen:
    """What the first SAMPLED pings of a declared side-scan topic show: samples per ping and slant range per
    channel, the frequencies."""

    def __init__(self, spec: custom.CustomTopic) -> None:
        self.spec, self.seen = spec, 0
        self.samples = {"port": set(), "starboard": set()}
        self.ranges = {"port": set(), "starboard": set()}
        self.frequencies: set[float] = set()

    def observe(self, msg: object) -> None:
        ping = custom.sidescan(msg, self.spec, self.seen)
        self.seen += 1
        for side, values, reach in (("port", ping.port, ping.port_range), ("starboard", ping.starboard, ping.starboard_range)):
            self.samples[side].add(len(values))
            self.ranges[side].add(round(reach, 3))
        if self.spec.frequency is not None:
            self.frequencies.add(round(custom.number(msg, self.spec.frequency), 3))

    def summary(self) -> dict:
        return {"channels": [{"side": side, "samples_per_ping": sorted(self.samples[side]),
                              "slant_ranges_m": sorted(self.ranges[side])} for side in ("port", "starboard")],
                "frequencies_khz": sorted(self.frequencies), "pings_sampled": self.seen}


def log_info(log) -> dict:
    """Summary of an open log (DiveLog or SurveyLog), as `auvpost info` prints it (one streaming pass)."""
    from auvpost.io.hydro.survey import SurveyLog, survey_info

    if isinstance(log, SurveyLog):
        return survey_info(log)
    reader = log.reader
    topics = log.topics()
    stamped = {
        t.name for t in topics
        if (fields := reader.typestore.fielddefs[t.msgtype][1]) and fields[0][1][1] == "std_msgs/msg/Header"
    }
    stats = {t.name: _Running() for t in topics}
    foreign = {t.name: _foreign(t.name, t.msgtype, reader.typestore.fielddefs) for t in topics
               if t.role is Role.OTHER and t.msgtype not in typestore().fielddefs}
    sidescans = {t.name: _SidescanSeen(log.declared[t.name]) for t in topics if t.role is Role.SIDESCAN}
    for conn, ts, raw in log.raw_messages([t.name for t in topics]):
        rec = ts * 1e-9
        st = stats[conn.topic]
        st.record(rec)
        seen = sidescans.get(conn.topic)
        if seen is not None and seen.seen < SAMPLED:
            with malformed(conn.topic, ts):
                seen.observe(reader.deserialize(raw, conn.msgtype))
        entry = foreign.get(conn.topic)
        if entry and "suggested" in entry and entry["_seen"] < SAMPLED:
            _observe(entry, reader.deserialize(raw, conn.msgtype))
        if conn.topic in stamped:
            st.stamp(rec, _raw_stamp(raw, reader.is2))
        elif conn.msgtype == TF_TYPE and not conn.topic.endswith("tf_static"):
            msg = reader.deserialize(raw, conn.msgtype)
            if msg.transforms:
                s = msg.transforms[0].header.stamp
                st.stamp(rec, s.sec + s.nanosec * 1e-9)
    out_topics = []
    roles: dict[str, dict] = {}
    for info in topics:
        st = stats[info.name]
        span = st.last_rec - st.first_rec
        info.rate_hz = (st.count - 1) / span if span > 0 else 0.0
        out_topics.append({"topic": info.name, "type": info.msgtype, "count": st.count,
                           "rate_hz": round(info.rate_hz, 3), "role": info.role.value})
        if info.name in foreign:
            entry = foreign[info.name]
            entry.pop("_seen", None)
            span = entry.pop("_angles", None)
            if span is not None and "suggested" in entry:
                entry["suggested"]["angle_unit"] = _angle_unit(span).value
                entry["angle_span"] = [round(v, 4) for v in span]
            out_topics[-1].update(entry)
        if info.name in sidescans:
            out_topics[-1]["sidescan"] = sidescans[info.name].summary()
        if st.n == 0:
            continue
        role = roles.setdefault(info.role.value, {"topics": [], "_stats": [], "largest_gap_s": 0.0, "non_monotonic": 0})
        role["topics"].append(info.name)
        role["_stats"].append(st)
        role["largest_gap_s"] = max(role["largest_gap_s"], st.max_gap)
        role["non_monotonic"] += st.backwards
    for role in roles.values():
        parts = role.pop("_stats")
        n = sum(p.n for p in parts)
        mean = sum(p.mean * p.n for p in parts) / n
        var = sum(p.m2 + p.n * (p.mean - mean) ** 2 for p in parts) / n
        role["stamp_offset_s"] = {"mean": mean, "std": float(np.sqrt(max(var, 0.0))),
                                  "min": min(p.lo for p in parts), "max": max(p.hi for p in parts)}
    return {
        "path": str(log.path),
        "start_time": log.start_time,
        "end_time": log.end_time,
        "duration_s": log.end_time - log.start_time if out_topics else 0.0,
        "messages": int(sum(t["count"] for t in out_topics)),
        "topics": out_topics,
        "roles": roles,
    }
