"""A real side-scan line (Sea Scan HD on an Iver2, 2013; ../shared/realdata/xtf): info, the waterfall, the
mosaic in its UTM zone, the wreck as a contact; damaged files as one clear line."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tests.helpers import REALDATA, assert_clean_error, run_cli

LINE = REALDATA / "xtf" / "scotsman-iver2.xtf"
pytestmark = pytest.mark.skipif(not LINE.exists(), reason=f"the real-data folder is not at {REALDATA}")


@pytest.fixture(scope="module")
def products(tmp_path_factory):
    ws = tmp_path_factory.mktemp("sss")
    result = run_cli("sidescan", LINE, "--out", ws)
    assert result.exit_code == 0, result.stderr
    return ws / "sidescan"


def test_info_gives_the_channels_and_the_pings():
    result = run_cli("info", LINE, "--json")
    assert result.exit_code == 0, result.stderr
    info = json.loads(result.stdout)
    assert info["pings"] == 461 and [c["side"] for c in info["channels"]] == ["port", "starboard"]
    assert info["samples_per_ping"] == [1024] and abs(info["slant_ranges_m"][0] - 30.0) < 0.1
    assert info["channels"][0]["frequency_khz"] == 600.0
    assert {"topic": "xtf/sonar", "type": "xtf/0", "count": 461, "rate_hz": info["ping_rate_hz"], "role": "sonar"} in info["topics"]


def test_the_waterfall_mosaic_and_the_wreck(products):
    import rasterio
    from PIL import Image

    waterfall = Image.open(products / "waterfall_scotsman-iver2.png")
    assert waterfall.size[1] == 461  # a row per ping
    with rasterio.open(products / "mosaic.tif") as ds:
        assert ds.crs.to_epsg() == 32619  # UTM 19 N: the St. Lawrence estuary at 68.8° W, 48.4° N
        assert ds.overviews(1) == [2, 4, 8, 16] and ds.res == (0.1, 0.1)
        values = ds.read(1)
        east, north = ds.xy(ds.height // 2, ds.width // 2)
    assert np.isfinite(values).mean() > 0.2
    assert 512_600 < east < 512_800 and 5_365_750 < north < 5_365_950
    contacts = json.loads((products / "contacts.json").read_text())
    wreck = contacts[0]  # the strongest: the wreck's hull and its long shadow, starboard, pings ~170–390
    # no survey of the wreck gives its height: the simulated scenes hold the estimator to 30 % (test_simulated.py)
    assert wreck["channel"] == "starboard" and 170 <= wreck["ping"] <= 390 and wreck["height"] > 1.0
    assert wreck["file"] == "scotsman-iver2.xtf" and 0 <= wreck["sample"] < 1024
    assert abs(wreck["lat"] - 48.4458) < 0.0005 and abs(wreck["lon"] + 68.8282) < 0.0005
    assert len(contacts) <= 4


def test_the_report_shows_the_lines_mosaic_and_contacts(products):
    ws = products.parent
    result = run_cli("report", ws, "--out", ws)
    assert result.exit_code == 0, result.stderr
    report = json.loads((ws / "report" / "report.json").read_text())["dives"][0]
    contacts = json.loads((products / "contacts.json").read_text())
    assert report["sidescan"] == {"crs": "EPSG:32619", "lines": 1, "pings": 461, "contacts": len(contacts)}
    assert [c["id"] for c in report["contacts"]] == [c["id"] for c in contacts]
    names = list(report["figures"])
    assert "side-scan mosaic" in names and "side-scan waterfall scotsman-iver2.xtf" in names
    assert sum(n.startswith("side-scan contact_") for n in names) == len(contacts)  # a snippet each
    page = (ws / "report" / "report.html").read_text()
    assert "<h3>Side-scan</h3>" in page


def test_damaged_lines_are_one_clear_line(tmp_path):
    raw = LINE.read_bytes()
    truncated = tmp_path / "truncated.xtf"
    truncated.write_bytes(raw[: len(raw) // 2 + 123])
    assert_clean_error(run_cli("sidescan", truncated, "--out", tmp_path / "ws1"), "truncated")
    assert_clean_error(run_cli("info", truncated), "truncated")
    starts = _ping_offsets()
    # no navigation: every ping's fix zeroed (SensorY / SensorX, doubles at bytes 160 / 168 of its header)
    blank = bytearray(raw)
    for offset in starts:
        blank[offset + 160: offset + 176] = bytes(16)
    nonav = tmp_path / "nonav.xtf"
    nonav.write_bytes(bytes(blank))
    assert_clean_error(run_cli("sidescan", nonav, "--out", tmp_path / "ws2"), "no navigation")
    assert not (tmp_path / "ws2" / "sidescan").exists()
    # a channel with no samples: the 100th ping's starboard channel header says 0 (NumSamples at byte 42 of its
    # 64-byte channel header, after the 256-byte ping header, the port channel's header and its 1024 × 2 bytes)
    empty = bytearray(raw)
    at = starts[100] + 256 + 64 + 2048 + 42
    empty[at: at + 4] = bytes(4)
    zero = tmp_path / "empty.xtf"
    zero.write_bytes(bytes(empty))
    assert_clean_error(run_cli("sidescan", zero, "--out", tmp_path / "ws3"), "ping 100 has no samples on its starboard")


def _ping_offsets() -> list[int]:
    """Byte offset of every ping packet in the line (each after the 1024-byte file header)."""
    import pyxtf

    gen = pyxtf.xtf_read_gen(str(LINE))
    next(gen)
    offsets, at = [], 1024
    for packet in gen:
        offsets.append(at)
        at += packet.NumBytesThisRecord
    return offsets
