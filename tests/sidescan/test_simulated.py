"""The simulator's side-scan (XTF beside the ROS log, the scene placed on the Earth by truth/georef.json): its
fixes and headings as a survey payload logs them, the mosaic in the scene's CRS over the objects."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from auvpost.geometry import quat_to_matrix
from auvpost.io.geo import Projection
from auvpost.io.xtf import XtfFile
from auvpost.sim.dive import PAYLOAD_EPOCH
from tests.helpers import assert_clean_error, run_cli


@pytest.fixture(scope="module")
def flat_survey(tmp_path_factory):
    root = tmp_path_factory.mktemp("sss_sim")
    dive = root / "dive"
    result = run_cli("simulate", "--scene", "flat", "--out", dive, "--no-photo", "--sidescan", "--duration", "80")
    assert result.exit_code == 0, result.stderr
    result = run_cli("sidescan", dive / "sidescan.xtf", "--out", root / "ws")
    assert result.exit_code == 0, result.stderr
    return dive, root / "ws" / "sidescan"


def test_the_payloads_fixes_and_headings_are_the_true_track_on_the_earth(flat_survey):
    dive, _ = flat_survey
    geo = json.loads((dive / "truth" / "georef.json").read_text())
    with (dive / "truth" / "trajectory.csv").open() as fh:
        rows = np.array([[float(v) for v in row] for row in list(csv.reader(fh))[1:]])
    with XtfFile(dive / "sidescan.xtf") as xtf:
        pings = list(xtf.pings())
    assert len(pings) > 300 and xtf.geographic
    t = np.array([p.t for p in pings]) - PAYLOAD_EPOCH
    projection = Projection(geo["crs"])
    east, north = projection.to_map([p.x for p in pings], [p.y for p in pings])
    true_x = np.interp(t, rows[:, 0], rows[:, 1])
    true_y = np.interp(t, rows[:, 0], rows[:, 2])
    assert np.abs(east - geo["origin_easting"] - true_x).max() < 0.05
    assert np.abs(north - geo["origin_northing"] - true_y).max() < 0.05
    # the logged heading is true north's; on the grid it is the vehicle's yaw (x east, y north of the zone)
    grid = projection.grid_heading([p.x for p in pings], [p.y for p in pings], [p.heading for p in pings])
    k = np.searchsorted(rows[:, 0], t).clip(0, len(rows) - 1)
    forward = np.array([quat_to_matrix(q)[:, 0] for q in rows[k, 4:8]])
    yaw = np.rad2deg(np.arctan2(forward[:, 0], forward[:, 1])) % 360
    wrapped = (grid - yaw + 180) % 360 - 180
    assert np.median(np.abs(wrapped)) < 1e-3  # against the nearest true pose's yaw (in turns it differs)
    convergence = (np.array([p.heading for p in pings]) - grid + 180) % 360 - 180
    assert 1.0 < np.median(np.abs(convergence)) < 3.0  # 5.73° E in zone 31 (3° E) at 59° N: ≈ 2.3° between the norths


def test_the_mosaic_lies_in_the_scenes_crs_over_its_objects(flat_survey):
    import rasterio

    dive, products = flat_survey
    geo = json.loads((dive / "truth" / "georef.json").read_text())
    slab = json.loads((dive / "truth" / "objects.json").read_text())["objects"][0]
    with rasterio.open(products / "mosaic.tif") as ds:
        assert ds.crs.to_string() == geo["crs"]
        lo = np.array(slab["bbox_min"][:2]) + [geo["origin_easting"], geo["origin_northing"]]
        hi = np.array(slab["bbox_max"][:2]) + [geo["origin_easting"], geo["origin_northing"]]
        window = rasterio.windows.from_bounds(lo[0], lo[1], hi[0], hi[1], ds.transform)
        over = ds.read(1, window=window)
    assert over.size > 500 and np.isfinite(over).mean() > 0.9  # the survey's swaths cover the slab
    summary = json.loads((products / "summary.json").read_text())
    assert summary["crs"] == geo["crs"] and summary["lines"][0]["fixes"] == summary["lines"][0]["pings"]
    # the bottom track follows the true altitude (7 m over the flat scene), within the beam's first-return offset
    assert abs(summary["lines"][0]["altitude_m"]["median"] - summary["lines"][0]["logged_altitude_median_m"]) < 1.0


def test_the_contact_is_matched_to_the_database_object(flat_survey, tmp_path):
    dive, products = flat_survey
    (contact,) = json.loads((products / "contacts.json").read_text())
    assert contact["matched_object"] == "slab_1"  # the dive folder's objects.yaml, placed by its auvpost.yaml
    geo = json.loads((dive / "truth" / "georef.json").read_text())
    slab = json.loads((dive / "truth" / "objects.json").read_text())["objects"][0]
    true = np.array(slab["centroid"][:2]) + [geo["origin_easting"], geo["origin_northing"]]
    assert np.hypot(contact["x"] - true[0], contact["y"] - true[1]) < 1.0
    assert json.loads((products / "summary.json").read_text())["matched"] == {"slab_1": contact["id"]}
    # a database in a local frame nothing places on the Earth cannot be matched: one line
    line = tmp_path / "line.xtf"
    line.write_bytes((dive / "sidescan.xtf").read_bytes())
    result = run_cli("sidescan", line, "--out", tmp_path / "ws", "--objects", dive / "objects.yaml")
    assert_clean_error(result, "nothing says where that frame lies")


def test_the_contacts_are_a_priori_objects_for_the_map(flat_survey, tmp_path):
    """WS/sidescan/objects.yaml: the contacts in the dive's frame, which the map's detections are matched to."""
    from auvpost.io.objects import load_objects

    dive, products = flat_survey
    (model,) = load_objects(products / "objects.yaml")
    slab = json.loads((dive / "truth" / "objects.json").read_text())["objects"][0]
    assert np.hypot(*(model.position[:2] - slab["centroid"][:2])) < 1.0
    assert abs(model.position[2] - slab["centroid"][2]) < 2 * model.depth_sigma
    result = run_cli("map", dive, "--out", tmp_path, "--objects", products / "objects.yaml")
    assert result.exit_code == 0, result.stderr
    (detection,) = json.loads((tmp_path / "map" / "detections.json").read_text())["detections"]
    assert detection["matched_object"] == model.id
