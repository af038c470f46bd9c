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


def _states(folder) -> tuple[np.ndarray, np.ndarray]:
    """(voxel keys, occupied) of a map's known voxels, keys as one integer each."""
    vm, _ = load_map(folder / "voxels.npz")
    ijk, lo = vm.known_voxels()
    key = ((ijk[:, 0].astype(np.int64) + 2**20) << 42) | ((ijk[:, 1].astype(np.int64) + 2**20) << 21) | (ijk[:, 2] + 2**20)
    return key, lo > 0


def test_the_two_files_map_to_the_same_voxels(both):
    _, maps = both
    (ka, oa), (kb, ob) = _states(maps["mcap"]), _states(maps["gsf"])
    common, ia, ib = np.intersect1d(ka, kb, assume_unique=True, return_indices=True)
    union = len(ka) + len(kb) - len(common)
    agree = np.count_nonzero(oa[ia] == ob[ib]) / union  # a voxel known to one side only: a disagreement
    occupied = np.count_nonzero(oa[ia] & ob[ib])
    iou = occupied / (np.count_nonzero(oa) + np.count_nonzero(ob) - occupied)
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
