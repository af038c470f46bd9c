"""A beam's return along its intensity profile: the echo's leading edge past the ring-down, above the profile's
noise floor for a run of bins — not its brightest bin."""

from __future__ import annotations

import json

import numpy as np

from auvpost.io.decode import ReturnDetector, first_returns
from tests.helpers import assert_clean_error, run_cli, write_sonar_image_log

BIN = 0.05


def _profiles(walls: np.ndarray, rng: np.random.Generator, bins: np.ndarray) -> np.ndarray:
    """Scanning-sonar-like profiles: ring-down near the head, Rayleigh speckle on a noise floor, an echo at each
    wall's range (leading edge, then decay), a weaker multipath echo at twice the range, a speckle spike before it."""
    out = rng.rayleigh(4.0, (len(walls), len(bins)))
    out += 250.0 * np.exp(-bins / 0.15)  # ring-down: the brightest bins of every profile
    for b, wall in enumerate(walls):
        k = int(round(wall / BIN))
        out[b, k:k + 4] += [120.0, 90.0, 60.0, 30.0]
        out[b, 2 * k:2 * k + 3] += [50.0, 30.0, 10.0]  # multipath behind the wall
        out[b, k // 2] += 80.0  # one bin of speckle: no return
    return out


def test_the_return_is_the_leading_edge_not_the_ring_down_nor_a_spike():
    rng = np.random.default_rng(4)
    bins = np.arange(0.0, 20.0, BIN)
    walls = rng.uniform(2.0, 9.0, 200)
    profiles = _profiles(walls, rng, bins)
    ranges, inten = first_returns(profiles, bins, ReturnDetector())
    # the wall's bin, for every beam — or the one before, where noise just ahead of the echo starts the run
    assert np.abs(ranges - walls).max() <= 1.5 * BIN + 1e-9 and np.mean(np.abs(ranges - walls) <= BIN / 2 + 1e-9) > 0.98
    assert np.mean(inten > 100) > 0.98
    brightest = bins[np.argmax(profiles, axis=1)]
    assert (brightest < 0.5).all()  # the rule this replaces would have put every return in the ring-down


def test_a_profile_of_noise_has_no_return_and_an_absolute_threshold_applies():
    rng = np.random.default_rng(5)
    bins = np.arange(0.0, 20.0, BIN)
    noise = rng.rayleigh(4.0, (50, len(bins))) + 250.0 * np.exp(-bins / 0.15)
    ranges, inten = first_returns(noise, bins, ReturnDetector())
    assert np.isposinf(ranges).all() and (inten == 0).all()  # nothing seen out to the last bin
    walls = np.full(50, 6.0)
    profiles = _profiles(walls, rng, bins)
    high, _ = first_returns(profiles, bins, ReturnDetector(threshold=200.0))
    assert np.isposinf(high).all()  # the echoes peak at ~125: none above 200
    low, _ = first_returns(profiles, bins, ReturnDetector(threshold=60.0))
    assert np.allclose(low, 6.0)
    assert np.isposinf(first_returns(profiles, bins, ReturnDetector(blanking=25.0))[0]).all()


def test_an_imaging_sonar_maps_its_walls(tmp_path):
    rng = np.random.default_rng(6)
    bins = np.arange(0.0, 12.0, BIN)
    profiles = _profiles(np.full(16, 5.0), rng, bins)
    write_sonar_image_log(tmp_path / "fls.mcap", bins=bins, pixels=np.clip(profiles.T, 0, 255).astype(np.uint8))
    assert run_cli("map", tmp_path / "fls.mcap", "--out", tmp_path / "ws").exit_code == 0
    summary = json.loads((tmp_path / "ws" / "map" / "summary.json").read_text())
    assert summary["beams_hit"] == 16 and summary["beams_invalid"] == 0


def test_nan_intensities_are_one_clear_line(tmp_path):
    pixels = np.full((100, 8), 1.0, np.float32)
    pixels[40, 3] = np.nan
    write_sonar_image_log(tmp_path / "nan.mcap", bins=np.arange(100) * BIN, pixels=pixels, dtype=8)  # float32
    assert_clean_error(run_cli("map", tmp_path / "nan.mcap", "--out", tmp_path / "ws"), "topic /fls/image")
    assert not (tmp_path / "ws" / "map").exists()
