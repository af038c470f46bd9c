"""The same simulated dive as a ROS log (MCAP) and as the GSF its sonar processor would write: one map, placed on
the Earth at the declared origin."""

from __future__ import annotations

import json

import numpy as np
import pytest
import rasterio

from auvpost.mapping.store import load_map
from auvpost.sim.dive import GSF_NAME, simulate
from tests.conftest import sim_config
from tests.helpers import run_cli


@pytest.fixture(scope="module")
def both(tmp_path_factory):
    root = tmp_path_factory.mktemp("gsf")
    dive = simulate(sim_config(scene="flat", seed=1, duration=60.0, gsf=True, photo_passes=False), root / "dive")
    maps = {}
    for name, source in (("mcap", dive), ("gsf", dive / GSF_NAME)):
        result = run_cli("map", source, "--out", root / f"ws_{name}")
        assert result.exit_code == 0, result.stderr
        maps[name] = root / f"ws_{name}" / "map"
    return dive, maps


def _states(folder) -> dict[tuple, bool]:
    vm, _ = load_map(folder / "voxels.npz")
    ijk, lo = vm.known_voxels()
    return dict(zip(map(tuple, ijk.tolist()), (lo > 0).tolist()))


def test_the_two_files_map_to_the_same_voxels(both):
    _, maps = both
    a, b = _states(maps["mcap"]), _states(maps["gsf"])
    union = a.keys() | b.keys()
    agree = sum(1 for k in union if k in a and k in b and a[k] == b[k]) / len(union)  # one side only: disagreement
    occupied_a, occupied_b = {k for k, v in a.items() if v}, {k for k, v in b.items() if v}
    iou = len(occupied_a & occupied_b) / len(occupied_a | occupied_b)
    assert agree >= 0.99 and iou >= 0.99, (agree, iou)


def test_both_maps_sit_at_the_declared_origin(both):
    dive, maps = both
    truth = json.loads((dive / "truth" / "georef.json").read_text())
    for folder in maps.values():
        georef = json.loads((folder / "summary.json").read_text())["georef"]
        assert georef["crs"] == truth["crs"]
        assert abs(georef["origin_easting"] - truth["origin_easting"]) < 1e-3
        assert abs(georef["origin_northing"] - truth["origin_northing"]) < 1e-3
    with rasterio.open(maps["mcap"] / "elevation.tif") as a, rasterio.open(maps["gsf"] / "elevation.tif") as b:
        assert a.crs.to_epsg() == b.crs.to_epsg() == int(truth["crs"].split(":")[1])
        assert np.allclose(a.bounds, b.bounds, atol=0.51)  # the same seabed, to a cell


def test_info_counts_the_gsf_pings_as_the_log_has_them(both):
    dive, _ = both
    gsf = json.loads(run_cli("info", dive / GSF_NAME, "--json").stdout)
    log = json.loads(run_cli("info", dive, "--json").stdout)
    sonar = next(t for t in log["topics"] if t["role"] == "sonar")
    assert gsf["pings"] == sonar["count"]
    assert next(t for t in gsf["topics"] if t["role"] == "sonar")["count"] == sonar["count"]
