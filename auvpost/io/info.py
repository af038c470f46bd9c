"""What is in a dive log: topics, types, counts, rates, roles, and the timing health of each role."""

from __future__ import annotations

import struct

import numpy as np

from auvpost.io.bag import DiveLog
from auvpost.io.decode import TF_TYPE


def _raw_stamp(raw: bytes, is_ros2: bool) -> float:
    """Header stamp straight from the serialised bytes: sec and nanosec sit at bytes 4 and 8 in both ROS 1
    (after the uint32 seq) and CDR (after the 4-byte encapsulation header)."""
    endian = "<" if (not is_ros2 or raw[1] == 1) else ">"
    sec, nsec = struct.unpack_from(endian + "iI", raw, 4)
    return sec + nsec * 1e-9


def _stats(values: list[float]) -> dict:
    a = np.asarray(values, float)
    if a.size == 0:
        return {}
    return {"mean": float(a.mean()), "std": float(a.std()), "min": float(a.min()), "max": float(a.max())}


def log_info(log: DiveLog) -> dict:
    """Summary of an open log, as `auvpost info` prints it (one pass over the raw messages)."""
    reader = log.reader
    topics = log.topics()
    by_topic = {t.name: t for t in topics}
    stamped = {
        t.name for t in topics
        if (fields := reader.typestore.fielddefs[t.msgtype][1]) and fields[0][1][1] == "std_msgs/msg/Header"
    }
    record: dict[str, list[float]] = {t.name: [] for t in topics}
    stamps: dict[str, list[float]] = {t.name: [] for t in topics}
    for conn, ts, raw in log.raw_messages([t.name for t in topics]):
        rec = ts * 1e-9
        record[conn.topic].append(rec)
        if conn.topic in stamped:
            stamps[conn.topic].append(_raw_stamp(raw, reader.is2))
        elif conn.msgtype == TF_TYPE and not conn.topic.endswith("tf_static"):
            msg = reader.deserialize(raw, conn.msgtype)
            if msg.transforms:
                s = msg.transforms[0].header.stamp
                stamps[conn.topic].append(s.sec + s.nanosec * 1e-9)
    out_topics = []
    roles: dict[str, dict] = {}
    for name, info in by_topic.items():
        rec = record[name]
        span = rec[-1] - rec[0] if len(rec) > 1 else 0.0
        info.rate_hz = (len(rec) - 1) / span if span > 0 else 0.0
        out_topics.append({"topic": name, "type": info.msgtype, "count": len(rec), "rate_hz": round(info.rate_hz, 3),
                           "role": info.role.value})
        st = stamps[name]
        if not st:
            continue
        offsets = [r - s for r, s in zip(rec, st)]
        gaps = np.diff(st) if len(st) > 1 else np.zeros(0)
        role = roles.setdefault(info.role.value, {"topics": [], "offsets": [], "largest_gap_s": 0.0, "non_monotonic": 0})
        role["topics"].append(name)
        role["offsets"].extend(offsets)
        if gaps.size:
            role["largest_gap_s"] = max(role["largest_gap_s"], float(gaps.max()))
            role["non_monotonic"] += int(np.sum(gaps < 0))
    for role in roles.values():
        role["stamp_offset_s"] = _stats(role.pop("offsets"))
    return {
        "path": str(log.path),
        "start_time": log.start_time,
        "end_time": log.end_time,
        "duration_s": log.end_time - log.start_time if out_topics else 0.0,
        "messages": int(sum(t["count"] for t in out_topics)),
        "topics": out_topics,
        "roles": roles,
    }
