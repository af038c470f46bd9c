"""Driver-specific message types by declaration (ingest.custom), decoded from the definitions in the log."""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from rosbags.typesys import get_types_from_msg

from auvpost.geometry import matrix_to_quat
from auvpost.io import encode
from auvpost.io.bag import DiveLog, ReadOptions
from auvpost.io.custom import CustomKind, CustomTopic
from auvpost.io.records import NavSample, Transform
from auvpost.io.writer import LogFormat, LogWriter
from auvpost.sim.sonar import SCAN_LINE_TYPE, scan_line_types
from tests.helpers import assert_clean_error, run_cli

FLOAT_LINE = "test_sonar_msgs/msg/FloatScanLine"
NAV_STATE = "vehicle_msgs/msg/NavState"
TYPES = {**scan_line_types(),
         **get_types_from_msg("std_msgs/Header header\nfloat32 bearing_deg\nfloat32 bin_size\nfloat32[] samples", FLOAT_LINE),
         **get_types_from_msg("std_msgs/Header header\ngeometry_msgs/Pose pose\nfloat64 altitude", NAV_STATE)}
PROFILE = {"topic": "/sonar/scan_line", "kind": "profile", "angle": "head_angle", "angle_unit": "grad",
           "intensities": "data", "range": "range"}


def _wall_line(i: int) -> np.ndarray:
    """200 bins over 10 m: noise, then a wall from 4 m."""
    data = np.random.default_rng(i).integers(0, 6, 200).astype(np.uint8)
    data[80:84] = 120
    return data


def _scan_log(path, *, data=None, angle: float | None = None, fmt: LogFormat = LogFormat.MCAP):
    with LogWriter(path, fmt, types=TYPES) as w:
        w.write("/tf_static", "tf2_msgs/msg/TFMessage", 0.0, encode.tf_message(
            w, [Transform("map", "sonar", np.array([0.0, 0.0, -2.0]), np.array([0.0, 0, 0, 1]))], 0.0))
        for i in range(40):
            t = 0.05 * i
            msg = w.msg(SCAN_LINE_TYPE, header=w.header(t, "sonar"), head_angle=np.float32(10.0 * i if angle is None else angle),
                        range=np.float32(10.0), sound_speed=np.float32(1500.0), gain=np.float32(0.5),
                        data=_wall_line(i) if data is None else data)
            w.write("/sonar/scan_line", SCAN_LINE_TYPE, t, msg)
    return path


def _config(tmp_path, entry: dict):
    path = tmp_path / "custom.yaml"
    path.write_text(yaml.safe_dump({"ingest": {"custom": [entry]}}))
    return path


@pytest.mark.parametrize("fmt", [LogFormat.MCAP, LogFormat.BAG])
def test_a_declared_scan_line_is_a_beam_along_its_head_angle(tmp_path, fmt):
    log = _scan_log(tmp_path / fmt.log_name(), fmt=fmt)
    opts = ReadOptions(custom=[CustomTopic(**{**PROFILE, "kind": CustomKind.PROFILE})])
    with DiveLog(log, options=opts) as dive:
        pings = list(dive.sonar())
    assert len(pings) == 40 and all(p.profiles and p.beam_count == 1 for p in pings)
    angles = np.array([np.arctan2(p.directions[0, 1], p.directions[0, 0]) for p in pings])
    assert np.allclose(np.unwrap(angles), 2 * np.pi * 10.0 * np.arange(40) / 400.0, atol=1e-6)
    assert np.allclose([p.ranges[0] for p in pings], 80.5 * 0.05, atol=1e-6)  # the leading bin's centre


def test_a_declared_navigation_type_reads_as_its_odometry_twin(tmp_path):
    rows = [NavSample(0.1 * i, np.array([0.5 * i, 1.0, -20.0]), matrix_to_quat(np.eye(3)), None, "map") for i in range(30)]
    with LogWriter(tmp_path / "nav.mcap", LogFormat.MCAP, types=TYPES) as w:
        for s in rows:
            pose = w.msg("geometry_msgs/msg/Pose", position=w.msg("geometry_msgs/msg/Point", x=s.position[0], y=s.position[1],
                                                                  z=s.position[2]),
                         orientation=w.msg("geometry_msgs/msg/Quaternion", x=0.0, y=0.0, z=0.0, w=1.0))
            w.write("/nav/state", NAV_STATE, s.t, w.msg(NAV_STATE, header=w.header(s.t, "map"), pose=pose, altitude=3.0))
    spec = CustomTopic(topic="/nav/state", kind=CustomKind.NAV, position="pose.position", orientation="pose.orientation")
    with DiveLog(tmp_path / "nav.mcap", options=ReadOptions(custom=[spec])) as dive:
        samples = list(dive.navigation())
    assert np.allclose([s.position for s in samples], [s.position for s in rows])
    assert np.allclose([s.orientation for s in samples], [s.orientation for s in rows])


@pytest.mark.parametrize("case", ["no bins", "nan", "angle", "field", "topic", "kind"])
def test_bad_declared_input_is_one_line_naming_topic_and_field(tmp_path, case):
    entry = dict(PROFILE)
    needle = "/sonar/scan_line"
    if case == "no bins":
        log = _scan_log(tmp_path / "x.mcap", data=np.zeros(0, np.uint8))
        needle = "no bins (field 'data'"
    elif case == "nan":
        with LogWriter(tmp_path / "x.mcap", LogFormat.MCAP, types=TYPES) as w:
            samples = np.full(100, 3.0, np.float32)
            samples[40] = np.nan
            w.write("/tf_static", "tf2_msgs/msg/TFMessage", 0.0, encode.tf_message(
                w, [Transform("map", "sonar", np.zeros(3), np.array([0.0, 0, 0, 1]))], 0.0))
            w.write("/sonar/scan_line", FLOAT_LINE, 0.0, w.msg(FLOAT_LINE, header=w.header(0.0, "sonar"),
                    bearing_deg=np.float32(10.0), bin_size=np.float32(0.05), samples=samples))
        log = tmp_path / "x.mcap"
        entry = {"topic": "/sonar/scan_line", "kind": "profile", "angle": "bearing_deg", "intensities": "samples",
                 "bin_size": "bin_size"}
        needle = "nan or infinite intensities (field 'samples'"
    elif case == "angle":
        log = _scan_log(tmp_path / "x.mcap", angle=450.0)
        needle = "(field 'head_angle') is out of range"
    else:
        log = _scan_log(tmp_path / "x.mcap")
        if case == "field":
            entry["intensities"] = "samples"
            needle = "has no field 'samples'"
        elif case == "topic":
            entry["topic"] = "/sonar/other"
            needle = "topic /sonar/other is not in"
        else:
            entry["range"] = "data"
            needle = "field 'data' is uint8[], which cannot be its range"
    result = run_cli("map", log, "--out", tmp_path / "ws", "--config", _config(tmp_path, entry))
    assert_clean_error(result, needle)
    assert "/sonar/" in result.stderr
    assert not (tmp_path / "ws" / "map").exists()
