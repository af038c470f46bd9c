"""A ROS log placed on the Earth: by its GNSS fixes against the navigation, or by a declared origin."""

from __future__ import annotations

import json

import rasterio

from auvpost.io.geo import LocalGrid
from tests.helpers import run_cli, write_survey_log


def test_gnss_fixes_place_the_log(tmp_path):
    truth = LocalGrid(-70.9, 42.35)  # Massachusetts Bay, UTM 19N
    log = write_survey_log(tmp_path / "dive.mcap", fixes=truth)
    result = run_cli("map", log, "--out", tmp_path / "ws", "--resolution", "0.5")
    assert result.exit_code == 0, result.stderr
    georef = json.loads((tmp_path / "ws" / "map" / "summary.json").read_text())["georef"]
    assert georef["crs"] == "EPSG:32619"
    assert abs(georef["origin_easting"] - truth.origin[0]) < 0.01 and abs(georef["origin_northing"] - truth.origin[1]) < 0.01
    with rasterio.open(tmp_path / "ws" / "map" / "elevation.tif") as ds:
        assert ds.crs.to_epsg() == 32619
        assert abs(ds.bounds.left - truth.origin[0] - 0.5) < 1.0  # the first ping is at x = 0.5 m


def test_a_declared_origin_wins_and_a_log_without_either_stays_local(tmp_path):
    log = write_survey_log(tmp_path / "dive.mcap")
    (tmp_path / "placed.yaml").write_text("ingest:\n  origin: [10.4, 63.43]\n  crs: EPSG:25832\n")
    result = run_cli("map", log, "--out", tmp_path / "a", "--resolution", "0.5", "--config", tmp_path / "placed.yaml")
    assert result.exit_code == 0, result.stderr
    georef = json.loads((tmp_path / "a" / "map" / "summary.json").read_text())["georef"]
    assert georef["crs"] == "EPSG:25832" and abs(georef["origin_lon"] - 10.4) < 1e-9
    result = run_cli("map", log, "--out", tmp_path / "b", "--resolution", "0.5")
    assert result.exit_code == 0, result.stderr
    assert json.loads((tmp_path / "b" / "map" / "summary.json").read_text())["georef"] is None
    with rasterio.open(tmp_path / "b" / "map" / "elevation.tif") as ds:
        assert ds.crs is None and ds.tags()["frame"] == "map"
