"""`auvpost plan` on the simulated scenes' maps: every plan passes the independent validator, and the planners do
what they are for (the RRT gathers more information per metre than a lawnmower; the NBV plan finds new views)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml

from tests.helpers import assert_clean_error, run_cli

EXTENT = {"manifold": (-18, 18, -18, 18), "flat": (-15, 15, -15, 15), "breakwater": (-35, 35, -25, 25)}


def _ws(mapped, scene):
    dive, map_dir = mapped[scene]
    return dive, map_dir.parent


def _summary(ws, name):
    return json.loads((ws / "plan" / name / "summary.json").read_text())


@pytest.mark.parametrize("scene", ["manifold", "flat", "breakwater"])
def test_survey_with_a_forbidden_zone_passes_the_check(mapped, scene):
    _, ws = _ws(mapped, scene)
    x0, x1, y0, y1 = EXTENT[scene]
    zone = f"{x0 + 3},{y1 - 10} {x0 + 10},{y1 - 10} {x0 + 10},{y1 - 3} {x0 + 3},{y1 - 3}"
    result = run_cli("plan", "survey", ws, "--polygon", f"{x0},{y0} {x1},{y0} {x1},{y1} {x0},{y1}",
                     "--forbidden", zone, f"--start={x0 - 10},{y0 - 10}", "--altitude", "6")
    assert result.exit_code == 0, result.stderr
    s = _summary(ws, "survey")
    assert s["check"]["ok"], s["check"]
    assert s["check"]["min_clearance_m"] >= 2.0 and s["tracks"] >= 2
    mission = ws / "plan" / "survey" / "mission.yaml"
    check = run_cli("plan", "check", mission, ws, "--forbidden", zone)
    assert check.exit_code == 0, check.stdout
    # the same mission is refused once the zone covers the area it flies through
    check = run_cli("plan", "check", mission, ws, "--forbidden", f"{x0},{y0} {x1},{y0} {x1},{y1} {x0},{y1}")
    assert check.exit_code == 1 and "forbidden_zone" in check.stdout
    geo = json.loads((ws / "plan" / "survey" / "tracks.geojson").read_text())
    plan = yaml.safe_load(mission.read_text())
    assert len(geo["features"]) == len(plan["elements"])
    # the dive declares its datum: RFC 7946 GeoJSON (lon, lat in WGS 84), the mission in both CRSs
    truth = json.loads((mapped[scene][0] / "truth" / "georef.json").read_text())
    lon, lat = np.array(geo["features"][0]["geometry"]["coordinates"])[:, :2].T
    assert "crs" not in geo and np.abs(lon - truth["origin_lon"]).max() < 0.01 and np.abs(lat - truth["origin_lat"]).max() < 0.01
    first = plan["elements"][0]
    local = np.array(first["path_projected"])[:, :2] - [truth["origin_easting"], truth["origin_northing"]]
    assert plan["georef"]["crs"] == truth["crs"] and np.allclose(local, np.array(first["path"])[:, :2], atol=2e-3)


@pytest.mark.parametrize("scene", ["manifold", "flat"])
def test_rrt_photo_passes_are_safe_and_beat_a_lawnmower(mapped, scene):
    dive, ws = _ws(mapped, scene)
    oid = yaml.safe_load((dive / "objects.yaml").read_text())["objects"][0]["id"]
    result = run_cli("plan", "photo", ws, "--object", oid)
    assert result.exit_code == 0, result.stderr
    s = _summary(ws, f"photo_{oid}")
    assert s["check"]["ok"], s["check"]
    assert s["information_per_m"] > s["lawnmower"]["information_per_m"]
    assert s["length_m"] <= 120.0
    mission = yaml.safe_load((ws / "plan" / f"photo_{oid}" / "mission.yaml").read_text())
    assert mission["elements"][0]["action"] == "survey_photography" and mission["elements"][0]["object"] == oid


def test_tour_and_scan_on_the_manifold(mapped):
    dive, ws = _ws(mapped, "manifold")
    result = run_cli("plan", "tour", ws, "--objects", dive / "objects.yaml", "--start=-25,-25,-5")
    assert result.exit_code == 0, result.stderr
    s = _summary(ws, "tour")
    assert s["check"]["ok"] and s["exact"] and s["transitions"] == 1
    elements = yaml.safe_load((ws / "plan" / "tour" / "mission.yaml").read_text())["elements"]
    assert {e["cp_set"] for e in elements} == {"A", "B"}
    assert all(e["action"] == "target_photography" and e["fallback_cp_sets"] for e in elements)
    result = run_cli("plan", "scan", ws, "--object", "manifold_1")
    assert result.exit_code == 0, result.stderr
    s = _summary(ws, "scan_manifold_1")
    assert s["check"]["ok"], s["check"]
    assert s["views"] >= 3 and all(f > 0 for f in s["frontier_per_view"])


def test_plan_errors_are_one_line(mapped, tmp_path):
    _, ws = _ws(mapped, "flat")
    assert_clean_error(run_cli("plan", "photo", tmp_path, "--object", "x"), "has no map")
    assert_clean_error(run_cli("plan", "photo", ws, "--object", "nope"), "not among the map's detections")
    assert_clean_error(run_cli("plan", "survey", ws, "--polygon", "0,0 1,1"), "not a valid polygon")
    assert_clean_error(run_cli("plan", "survey", ws, "--polygon", "0,0 a,1 2,2"), "cannot read a polygon")
    bad = tmp_path / "bad.yaml"
    bad.write_text("format: something-else\n")
    assert_clean_error(run_cli("plan", "check", bad, ws), "not an auvpost mission")
