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


def assert_every_object_is_a_contact(dive, products):
    """Issue 27's bar against the simulator's truth: each object a contact within 1.0 m of its true centre, its
    height within 30 %, at most one other contact per 10,000 m² of the mosaic's seabed."""
    geo = json.loads((dive / "truth" / "georef.json").read_text())
    contacts = json.loads((products / "contacts.json").read_text())
    xy = np.array([[c["x"] - geo["origin_easting"], c["y"] - geo["origin_northing"]] for c in contacts]).reshape(-1, 2)
    matched = set()
    for obj in json.loads((dive / "truth" / "objects.json").read_text())["objects"]:
        distance = np.hypot(*(xy - np.array(obj["centroid"][:2])).T)
        k = int(np.argmin(distance))
        height = obj["bbox_max"][2] - obj["bbox_min"][2]
        assert distance[k] < 1.0, (obj["id"], distance[k])
        assert abs(contacts[k]["height"] / height - 1.0) <= 0.3, (obj["id"], contacts[k]["height"], height)
        matched.add(k)
    mosaic = json.loads((products / "summary.json").read_text())["mosaic"]
    seabed = mosaic["cells_filled"] * mosaic["resolution"] ** 2
    assert len(contacts) - len(matched) <= seabed / 10_000, (len(contacts), seabed)


def test_the_flat_scenes_slab_is_a_contact(flat_survey):
    assert_every_object_is_a_contact(*flat_survey)


@pytest.mark.parametrize("scene, seed", [("manifold", 2), ("breakwater", 2)])
def test_every_object_of_a_scene_is_a_contact(tmp_path, scene, seed):
    """Seeds the contact search was not tuned on (benchmarks/accuracy_sidescan.py: TUNED)."""
    dive = tmp_path / "dive"
    result = run_cli("simulate", "--scene", scene, "--seed", seed, "--out", dive, "--no-photo", "--sidescan")
    assert result.exit_code == 0, result.stderr
    result = run_cli("sidescan", dive / "sidescan.xtf", "--out", tmp_path / "ws")
    assert result.exit_code == 0, result.stderr
    products = tmp_path / "ws" / "sidescan"
    assert_every_object_is_a_contact(dive, products)
    # each object's contact read off the mosaic (the centre of the cell it falls in): within a cell + 0.5 m of the truth
    import rasterio

    geo = json.loads((dive / "truth" / "georef.json").read_text())
    contacts = json.loads((products / "contacts.json").read_text())
    with rasterio.open(products / "mosaic.tif") as ds:
        cells = [ds.xy(*ds.index(c["x"], c["y"])) for c in contacts]
        resolution = ds.res[0]
    for obj in json.loads((dive / "truth" / "objects.json").read_text())["objects"]:
        true = np.array(obj["centroid"][:2]) + [geo["origin_easting"], geo["origin_northing"]]
        assert min(np.hypot(*(np.array(cell) - true)) for cell in cells) <= resolution + 0.5, obj["id"]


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


def test_the_ros_logs_side_scan_topic_gives_the_same_contact(flat_survey, tmp_path):
    """The same pings as the driver's own message in the dive log (declared in the dive's auvpost.yaml, port from
    the far range in, samples by their travel time), placed by the logged navigation and the transducer's TF."""
    dive, products = flat_survey
    result = run_cli("info", dive, "--json")
    assert result.exit_code == 0, result.stderr
    (topic,) = [t for t in json.loads(result.stdout)["topics"] if t["role"] == "sidescan"]
    assert topic["sidescan"]["frequencies_khz"] == [600.0]
    # 6 × the flat scene's survey altitude (7 m) of slant range, in samples of 3 cm
    assert [c["samples_per_ping"] for c in topic["sidescan"]["channels"]] == [[1400], [1400]]
    assert [c["slant_ranges_m"][0] for c in topic["sidescan"]["channels"]] == pytest.approx([42.0, 42.0], abs=0.01)
    result = run_cli("sidescan", dive / "dive.mcap", "--out", tmp_path / "ws")
    assert result.exit_code == 0, result.stderr
    (from_xtf,) = json.loads((products / "contacts.json").read_text())
    (from_log,) = json.loads((tmp_path / "ws" / "sidescan" / "contacts.json").read_text())
    assert from_log["file"] == "dive.mcap" and from_log["matched_object"] == "slab_1"
    assert abs(from_log["ping"] - from_xtf["ping"]) <= 2 and from_log["channel"] == from_xtf["channel"]
    # the log's navigation is the vehicle's estimate (the XTF's fixes are the true track): within its error
    assert np.hypot(from_log["x"] - from_xtf["x"], from_log["y"] - from_xtf["y"]) < 0.5
    assert from_log["height"] == pytest.approx(from_xtf["height"], rel=0.05)


def _sidescan_log(path, port):
    from auvpost.io import encode
    from auvpost.io.records import NavSample
    from auvpost.io.writer import LogFormat, LogWriter
    from auvpost.sim.sonar import SIDESCAN_TOPIC, SIDESCAN_TYPE, sidescan_types

    with LogWriter(path, LogFormat.MCAP, types=sidescan_types()) as w:
        for i, t in enumerate(np.arange(0.0, 3.0, 0.1)):
            s = NavSample(float(t), np.array([t, 0.0, -5.0]), np.array([0, 0, 0, 1.0]), np.eye(6) * 0.01, "map")
            w.write("/nav/odometry", "nav_msgs/msg/Odometry", float(t), encode.navigation(w, s, "nav_msgs/msg/Odometry"))
            if i % 5 == 2:
                w.write(SIDESCAN_TOPIC, SIDESCAN_TYPE, float(t), w.msg(
                    SIDESCAN_TYPE, header=w.header(float(t), "sidescan"), frequency=np.float32(600),
                    sound_speed=np.float32(1500), sample_interval=np.float32(4e-5), port=port,
                    starboard=np.full(64, 100, np.uint16)))
    return path


def test_bad_side_scan_logs_are_one_line(flat_survey, tmp_path):
    import yaml

    from auvpost.sim.sonar import sidescan_declaration

    dive, _ = flat_survey
    declared = {"ingest": {"origin": [5.73, 58.97], "custom": [sidescan_declaration()]}}
    empty = tmp_path / "empty"
    empty.mkdir()
    _sidescan_log(empty / "dive.mcap", np.zeros(0, np.uint16))
    (empty / "auvpost.yaml").write_text(yaml.safe_dump(declared))
    result = run_cli("sidescan", empty / "dive.mcap", "--out", tmp_path / "ws")
    assert_clean_error(result, "no samples on its port channel")
    undeclared = tmp_path / "undeclared"
    undeclared.mkdir()
    _sidescan_log(undeclared / "dive.mcap", np.full(64, 100, np.uint16))
    result = run_cli("sidescan", undeclared / "dive.mcap", "--out", tmp_path / "ws")
    assert_clean_error(result, "no side-scan topic declared")
    (undeclared / "auvpost.yaml").write_text(yaml.safe_dump({"ingest": {"custom": declared["ingest"]["custom"]}}))
    result = run_cli("sidescan", undeclared / "dive.mcap", "--out", tmp_path / "ws")
    assert_clean_error(result, "nothing places the log's world frame on the earth")
    assert not (tmp_path / "ws" / "sidescan").exists()
