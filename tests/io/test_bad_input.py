"""Bad input: one clear line, exit code 2, no traceback, inputs untouched and no partial output."""

from __future__ import annotations

import hashlib
import logging
import sqlite3

import numpy as np
import pytest
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Writer2
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from auvpost.io.bag import DiveLog
from auvpost.io.errors import IngestError
from auvpost.io.nav import GapPolicy
from auvpost.io.writer import LogFormat
from tests.helpers import assert_clean_error, run_cli, write_survey_log


def _digest(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _no_partial(ws):
    leftovers = [p.name for p in ws.iterdir()] if ws.exists() else []
    assert "map" not in leftovers and not any(n.endswith(".partial") for n in leftovers), leftovers


@pytest.mark.parametrize("fmt", [LogFormat.MCAP, LogFormat.BAG])
def test_truncated_log(tmp_path, fmt):
    log = write_survey_log(tmp_path / fmt.log_name(), fmt=fmt, pings=200)
    data = log.read_bytes()
    cut = tmp_path / f"cut{log.suffix}"
    cut.write_bytes(data[: len(data) // 2])
    before = _digest(cut)
    for args in (["info", cut], ["map", cut, "--out", tmp_path / "ws"]):
        result = run_cli(*args)
        assert_clean_error(result, "truncated")
    assert _digest(cut) == before
    _no_partial(tmp_path / "ws")


def test_empty_log(tmp_path):
    w = Writer1(tmp_path / "empty2.bag")
    w.open()
    w.close()
    result = run_cli("info", tmp_path / "empty2.bag")
    assert_clean_error(result, "no readable topics")


def test_missing_required_topic(tmp_path):
    log = write_survey_log(tmp_path / "nav_only.mcap", with_sonar=False)
    result = run_cli("map", log, "--out", tmp_path / "ws")
    assert_clean_error(result, "no sonar topic")
    _no_partial(tmp_path / "ws")
    result = run_cli("map", log, "--out", tmp_path / "ws", "--sonar-topic", "/does/not/exist")
    assert_clean_error(result, "not in the log")


def _humble_bag_with_vendor_type(path, *, with_nav_from=None):
    """A ROS 2 db3 bag as Humble writes them: no message definitions stored, one vendor type among known ones."""
    store = get_typestore(Stores.ROS2_HUMBLE)
    store.register(get_types_from_msg("float64 value", "vendor_msgs/msg/Thing"))
    w = Writer2(path, version=8, storage_plugin=StoragePlugin.SQLITE3)
    w.open()
    conn = w.add_connection("/vendor/thing", "vendor_msgs/msg/Thing", typestore=store)
    w.write(conn, 1, store.serialize_cdr(store.types["vendor_msgs/msg/Thing"](value=1.0), "vendor_msgs/msg/Thing"))
    if with_nav_from is not None:
        with DiveLog(with_nav_from) as log:
            nav = [(c, ts, raw) for c, ts, raw in log.raw_messages(["/nav/odometry"])]
        conn2 = w.add_connection("/nav/odometry", "nav_msgs/msg/Odometry", typestore=store)
        for _, ts, raw in nav:
            w.write(conn2, ts, raw)
    w.close()
    db = next(path.glob("*.db3"))
    with sqlite3.connect(db) as con:
        con.execute("DELETE FROM message_definitions")
    return path


def test_unknown_message_type_is_skipped_with_a_warning(tmp_path, caplog):
    alone = _humble_bag_with_vendor_type(tmp_path / "alone")
    result = run_cli("info", alone)
    assert_clean_error(result, "no readable topics")  # the only topic was skipped
    source = write_survey_log(tmp_path / "nav.mcap")
    mixed = _humble_bag_with_vendor_type(tmp_path / "mixed", with_nav_from=source)
    with caplog.at_level(logging.WARNING, logger="auvpost"):
        with DiveLog(mixed) as log:
            names = {t.name for t in log.topics()}
            assert len(list(log.navigation())) > 10
    assert names == {"/nav/odometry"}
    assert "unknown message type vendor_msgs/msg/Thing" in caplog.text


def test_non_monotonic_navigation_stamps(tmp_path):
    times = np.arange(0.0, 12.0, 0.1)
    times[40], times[41] = times[41], times[40]
    log = write_survey_log(tmp_path / "jumpy.mcap", nav_times=times)
    result = run_cli("map", log, "--out", tmp_path / "ws")
    assert_clean_error(result, "stamps go backwards")
    _no_partial(tmp_path / "ws")


def test_nan_ranges_are_skipped_and_counted(tmp_path):
    beams = 32
    ang = np.linspace(-0.8, 0.8, beams)
    ranges = np.tile(10.0 / np.cos(ang), (50, 1))
    ranges[:, ::4] = np.nan
    log = write_survey_log(tmp_path / "nan.mcap", ranges=ranges, beams=beams)
    result = run_cli("map", log, "--out", tmp_path / "ws")
    assert result.exit_code == 0, result.stderr
    import json
    summary = json.loads((tmp_path / "ws" / "map" / "summary.json").read_text())
    assert summary["beams_invalid"] == 50 * beams // 4
    assert summary["beams_hit"] == 50 * beams * 3 // 4
    all_nan = write_survey_log(tmp_path / "allnan.mcap", ranges=np.full((50, beams), np.nan), beams=beams)
    result = run_cli("map", all_nan, "--out", tmp_path / "ws2")
    assert_clean_error(result, "no usable sonar returns")
    _no_partial(tmp_path / "ws2")


def test_navigation_gap(tmp_path):
    nav = np.concatenate([np.arange(0.0, 4.0, 0.1), np.arange(8.0, 12.0, 0.1)])  # no navigation for 4 s
    log = write_survey_log(tmp_path / "gap.mcap", nav_times=nav)
    with DiveLog(log) as dive:
        track = dive.nav_track()
    with pytest.raises(IngestError, match="no navigation at t=5.000"):
        track.interpolate(np.array([1.0, 5.0]))
    _, _, ok = track.interpolate(np.array([1.0, 5.0, 9.0]), policy=GapPolicy.SKIP)
    assert ok.tolist() == [True, False, True]
    result = run_cli("map", log, "--out", tmp_path / "ws")  # documented skip: pings in the gap are dropped
    assert result.exit_code == 0, result.stderr
    import json
    summary = json.loads((tmp_path / "ws" / "map" / "summary.json").read_text())
    in_gap = sum(1 for i in range(50) if nav[39] < 0.5 + i / 5.0 < nav[40])
    assert summary["beams_without_navigation"] == in_gap * 32
    info = run_cli("info", log, "--json")
    assert info.exit_code == 0
    assert json.loads(info.stdout)["roles"]["navigation"]["largest_gap_s"] == pytest.approx(4.1, abs=1e-6)


def test_not_a_log(tmp_path):
    assert_clean_error(run_cli("info", tmp_path / "missing.mcap"), "missing.mcap does not exist")
    assert_clean_error(run_cli("info", tmp_path), f"no dive log found in folder {tmp_path}")
    bad = tmp_path / "objects.yaml"
    bad.write_text("objects: [ {id: a, position: [1, 2]} ]")
    log = write_survey_log(tmp_path / "ok.mcap")
    result = run_cli("map", log, "--out", tmp_path / "ws", "--objects", bad)
    assert_clean_error(result, "position")
    _no_partial(tmp_path / "ws")


def test_debug_shows_the_traceback(tmp_path):
    result = run_cli("--debug", "info", tmp_path / "missing.mcap")
    assert result.exit_code != 0 and result.exception is not None
