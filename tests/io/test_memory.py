"""Streaming: reading a log ten times longer must not raise peak memory materially."""

from __future__ import annotations

import tracemalloc

import numpy as np

from auvpost.io.bag import DiveLog
from auvpost.io.info import log_info
from tests.helpers import write_survey_log


def _peak_while_streaming(path) -> tuple[int, int]:
    tracemalloc.start()
    tracemalloc.reset_peak()
    count = 0
    with DiveLog(path) as log:
        for ping in log.sonar():
            count += int(np.isfinite(ping.ranges).sum() > 0)
        for _ in log.navigation():
            pass
        assert log_info(log)["messages"] > count  # the statistics of `auvpost info` stream too
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return peak, count


def test_peak_memory_does_not_grow_with_log_length(tmp_path):
    short = write_survey_log(tmp_path / "short.mcap", pings=200, beams=256)
    long = write_survey_log(tmp_path / "long.mcap", pings=2000, beams=256)
    assert long.stat().st_size > 9 * short.stat().st_size
    peak_short, n_short = _peak_while_streaming(short)
    peak_long, n_long = _peak_while_streaming(long)
    assert (n_short, n_long) == (200, 2000)
    assert peak_long < 1.5 * peak_short + 2_000_000, (peak_short, peak_long)
