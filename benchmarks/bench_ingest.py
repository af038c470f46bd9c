"""Ingest overhead: auvpost's typed decode against bare AnyReader + deserialize on the same log.

    .venv/bin/python benchmarks/bench_ingest.py [LOG]

LOG defaults to a 10-minute simulated survey (made once under benchmarks/data/). Times the sonar and navigation
streams (the bulk of a dive's messages) both ways, interleaved, best of five, and the sample dive's stereo stream
separately (auvpost pairs and JPEG-decodes there, which bare deserialisation does not). Last line:
ratio_ingest_overhead=X (auvpost time / bare time; goal ≤ 1.3).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import REPO, SAMPLE, ensure_dive  # noqa: E402
from rosbags.highlevel import AnyReader  # noqa: E402

from auvpost.io.bag import DiveLog, find_log  # noqa: E402
from auvpost.io.msgs import typestore  # noqa: E402
from auvpost.io.records import Role  # noqa: E402


def bare(path: Path, topics: list[str]) -> tuple[int, float]:
    t0 = time.perf_counter()
    n = 0
    with AnyReader([path], default_typestore=typestore()) as reader:
        conns = [c for c in reader.connections if c.topic in topics]
        for conn, _, raw in reader.messages(connections=conns):
            reader.deserialize(raw, conn.msgtype)
            n += 1
    return n, time.perf_counter() - t0


def auvpost_decode(path: Path, streams: list[str]) -> tuple[int, float]:
    t0 = time.perf_counter()
    n = 0
    with DiveLog(path) as log:
        for name in streams:
            for _ in getattr(log, name)():
                n += 1 if name != "stereo" else 2
    return n, time.perf_counter() - t0


def main() -> None:
    default = ensure_dive(REPO / "benchmarks" / "data" / "survey600", "--duration", "600", "--no-photo", "--seed", "11")
    path = find_log(Path(sys.argv[1]) if len(sys.argv) > 1 else default)
    with DiveLog(path) as log:
        sonar, nav = log.topic_for(Role.SONAR), log.topic_for(Role.NAVIGATION)
    runs_bare, runs_auv = [], []
    for _ in range(5):  # interleaved, so that drifts of the machine hit both alike
        runs_bare.append(bare(path, [sonar, nav]))
        runs_auv.append(auvpost_decode(path, ["sonar", "navigation"]))
    (n_bare, t_bare), (n_auv, t_auv) = min(runs_bare, key=lambda r: r[1]), min(runs_auv, key=lambda r: r[1])
    assert n_bare == n_auv, (n_bare, n_auv)
    print(f"log: {path}")
    print(f"sonar+nav  bare AnyReader+deserialize: {n_bare} msgs in {t_bare:.3f} s = {n_bare / t_bare:,.0f} msg/s")
    print(f"sonar+nav  auvpost typed records:      {n_auv} msgs in {t_auv:.3f} s = {n_auv / t_auv:,.0f} msg/s")
    sample = find_log(SAMPLE)
    with DiveLog(sample) as log:
        left, right = log.topic_for(Role.STEREO_LEFT), log.topic_for(Role.STEREO_RIGHT)
    n_b, t_b = bare(sample, [left, right])
    n_a, t_a = auvpost_decode(sample, ["stereo"])
    print(f"stereo (sample dive) bare deserialize: {n_b / t_b:,.0f} msg/s; auvpost paired + JPEG-decoded: {n_a / t_a:,.0f} msg/s")
    print(f"ratio_ingest_overhead={t_auv / t_bare:.3f}")


if __name__ == "__main__":
    main()
