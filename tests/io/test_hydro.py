"""Real echosounder files (../shared/realdata: Kongsberg .kmall and .all, GSF): info states the files' own record
counts, and the map's seabed lies on the files' own soundings."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
import tifffile

from auvpost.io.hydro.survey import SurveyLog
from auvpost.mapping.store import load_map
from auvpost.mapping.voxels import logodds
from tests.conftest import REPO
from tests.helpers import REALDATA, assert_clean_error, run_cli

pytestmark = pytest.mark.skipif(not REALDATA.exists(), reason=f"the real-data folder is not at {REALDATA}")

# file: (ping records, beams per ping, sonar, the record types' counts, voxel edge for its depth) — the counts as the
# files' own headers state them (../shared/realdata/README.md)
FILES = {
    "kmall/em2042_6pings.kmall": (6, [400, 512], "EM 2042", {"#MRZ": 6, "#SPO": 3}, 0.2),
    "kmall/em2040p_25pings.kmall": (25, [512], "EM 2040", {"#MRZ": 25, "#SPO": 2}, 0.1),
    "all/0077_20221109_123655_Belgica.all": (9, [256], "EM 2040", {"X": 9, "N": 10}, 0.25),
    "all/em710_9pings.all": (9, [400], "EM 710", {"X": 9, "N": 9}, 2.0),
    "gsf/GSF3_08_test_file.gsf": (8, [432], "EM 302", {"SWATH_BATHYMETRY_PING": 8, "ATTITUDE": 111}, 25.0),
}
ROLE_OF = {"#MRZ": "sonar", "#SPO": "navigation", "X": "sonar", "SWATH_BATHYMETRY_PING": "sonar", "N": "other",
           "ATTITUDE": "imu"}


@pytest.mark.parametrize("name", FILES)
def test_info_states_the_files_own_counts(name):
    pings, beams, sonar, counts, _ = FILES[name]
    result = run_cli("info", REALDATA / name, "--json")
    assert result.exit_code == 0, result.stderr
    info = json.loads(result.stdout)
    assert info["pings"] == pings and info["sonar"] == sonar
    assert info["files"][0]["beams_per_ping"] == beams
    topics = {t["topic"]: t for t in info["topics"]}
    for record, count in counts.items():
        assert topics[record]["count"] == count and topics[record]["role"] == ROLE_OF[record], record
    extent = info["files"][0]["extent"]
    assert extent["lon"][0] <= extent["lon"][1] and -90 <= extent["lat"][0] <= 90
    assert info["georef"]["crs"].startswith("EPSG:32")  # the data's UTM zone


@pytest.mark.parametrize("name", FILES)
def test_the_map_seabed_lies_on_the_files_soundings(name, tmp_path):
    resolution = FILES[name][4]
    result = run_cli("map", REALDATA / name, "--out", tmp_path, "--resolution", str(resolution))
    assert result.exit_code == 0, result.stderr
    m = tmp_path / "map"
    summary = json.loads((m / "summary.json").read_text())
    with SurveyLog(REALDATA / name) as survey:
        soundings = np.concatenate(list(survey.soundings()))
        assert summary["georef"]["crs"] == survey.georef.crs.to_string()
    g = summary["elevation_grid"]
    elevation = tifffile.imread(m / "elevation.tif")[::-1]
    col = np.floor((soundings[:, 0] - g["x0"]) / resolution).astype(int)
    row = np.floor((soundings[:, 1] - g["y0"]) / resolution).astype(int)
    assert (col >= 0).all() and (row >= 0).all() and (row < elevation.shape[0]).all() and (col < elevation.shape[1]).all()
    assert np.median(np.abs(elevation[row, col] - soundings[:, 2])) <= resolution
    # the occupancy map: the occupied voxel nearest each sounding is within one voxel of it
    vm, _ = load_map(m / "voxels.npz")
    ijk, lo = vm.known_voxels()
    occupied = vm.centers(ijk[lo > logodds(0.5)])
    from scipy.spatial import cKDTree

    distance, _ = cKDTree(occupied).query(soundings)
    assert np.median(distance) <= resolution


def test_kmall_soundings_land_where_the_file_puts_them():
    """The placement (projection, meridian convergence, along / across on the heading) against the geographic
    position the .kmall itself states for every sounding."""
    path = REALDATA / "kmall" / "em2042_6pings.kmall"
    with SurveyLog(path) as survey:
        grid = survey.georef
        for ping, xyz in zip(survey.swaths(), survey.soundings()):
            lon, lat = ping.geographic[ping.valid].T
            e, n = grid.to_map(lon, lat)
            off = np.hypot(e - grid.origin[0] - xyz[:, 0], n - grid.origin[1] - xyz[:, 1])
            assert np.max(off) < 0.02


def test_a_chosen_crs_places_the_map_in_it(tmp_path):
    path = REALDATA / "kmall" / "em2042_6pings.kmall"
    result = run_cli("map", path, "--out", tmp_path, "--resolution", "0.5", "--crs", "EPSG:25831")
    assert result.exit_code == 0, result.stderr
    import rasterio

    with rasterio.open(tmp_path / "map" / "elevation.tif") as ds:
        assert ds.crs.to_epsg() == 25831
        assert ds.overviews(1) or min(ds.shape) < 16
        easting, northing = ds.xy(ds.height // 2, ds.width // 2)
    with SurveyLog(path) as survey:
        lon, lat = next(survey.swaths()).lon, 51.2448
    from pyproj import Transformer

    e, n = Transformer.from_crs("EPSG:4326", "EPSG:25831", always_xy=True).transform(lon, lat)
    assert abs(easting - e) < 30 and abs(northing - n) < 30  # the swath is ±15 m about the ship


def test_a_folder_of_lines_is_one_survey(tmp_path):
    for name in ("em2042_6pings.kmall", "em2040p_25pings.kmall"):
        shutil.copy(REALDATA / "kmall" / name, tmp_path / name)  # MPL-2.0 files, copied only into the test's tmp
    result = run_cli("info", tmp_path, "--json")
    assert result.exit_code == 0, result.stderr
    info = json.loads(result.stdout)
    assert info["pings"] == 31 and len(info["files"]) == 2


def test_damaged_and_foreign_files_give_one_line(tmp_path):
    data = (REALDATA / "kmall" / "em2040p_25pings.kmall").read_bytes()
    cut = tmp_path / "cut.kmall"
    cut.write_bytes(data[: len(data) // 2])
    assert_clean_error(run_cli("info", cut), "truncated")
    other = tmp_path / "notes.all"
    other.write_bytes(b"\x40\x00\x00\x00" + b"x" * 64)
    assert_clean_error(run_cli("map", other, "--out", tmp_path / "ws"), "not a Kongsberg .all file")
    gsf = tmp_path / "broken.gsf"
    gsf.write_bytes((REALDATA / "gsf" / "GSF3_08_test_file.gsf").read_bytes()[:30000])
    assert_clean_error(run_cli("info", gsf), "GSF")


def test_deep_water_at_a_fine_voxel_stops_with_the_resolution_to_use(tmp_path):
    result = run_cli("map", REALDATA / "gsf" / "GSF3_08_test_file.gsf", "--out", tmp_path)  # 4 km deep, 0.1 m voxels
    assert_clean_error(result, "give --resolution 7")


def test_the_survey_pipeline_runs_on_survey_files(tmp_path):
    files = [REALDATA / "kmall" / "em2040p_25pings.kmall", REALDATA / "all" / "em710_9pings.all"]
    result = run_cli("run", REPO / "pipelines" / "survey.yaml", *files, "--out", tmp_path, "--set", "map.resolution=0.5")
    assert result.exit_code == 0, result.stderr
    for f in files:
        summary = json.loads((tmp_path / f.stem / "map" / "summary.json").read_text())
        assert summary["pings"] == FILES[f"{f.parent.name}/{f.name}"][0] and summary["georef"]["crs"].startswith("EPSG:326")
