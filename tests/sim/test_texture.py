"""The procedural texture is band-limited to the pixel footprint: octaves a pixel cannot resolve fade to their mean."""

from __future__ import annotations

import numpy as np

from auvpost.sim.config import CameraConfig
from auvpost.sim.sensors import calibrations
from auvpost.sim.texture import GRAIN_SCALE, albedo, fbm, resolved


def _points(n: int = 2000) -> np.ndarray:
    return np.random.default_rng(0).uniform(-2, 2, (n, 3))


def test_octaves_fade_smoothly_between_half_and_two_footprints():
    fp = np.array([0.1, 0.02, 0.008, 0.005])  # features 0.1, 0.5, 1.25 and 2 footprints wide
    np.testing.assert_allclose(resolved(0.01, fp), [0.0, 0.0, 0.5, 1.0])
    assert resolved(0.01, None) == 1.0


def test_fbm_keeps_every_octave_when_resolved_and_only_the_mean_when_not():
    p = _points()
    full = fbm(p, seed=3, scale=0.05, octaves=3)
    np.testing.assert_allclose(fbm(p, seed=3, scale=0.05, octaves=3, footprint=np.full(len(p), 1e-4)), full)
    np.testing.assert_allclose(fbm(p, seed=3, scale=0.05, octaves=3, footprint=np.full(len(p), 1.0)), 0.5)
    assert full.std() > 0.05


def test_the_grain_shows_close_up_and_averages_out_far_away():
    """Albedo differences between points a grain feature apart, seen by the default camera: several times larger
    where its pixels resolve the grain (1.5 m away) than where they do not (8 m)."""
    p = _points()
    q = p + np.array([GRAIN_SCALE, 0.0, 0.0])
    steel = np.ones(len(p), np.int64)

    def contrast(footprint: float) -> float:
        fp = np.full(len(p), footprint)
        return float(np.abs(albedo(p, steel, 1, fp) - albedo(q, steel, 1, fp)).mean())

    f = calibrations(CameraConfig())[0].K[0, 0]  # px: a pixel's footprint at range r is r / f
    close, far = contrast(1.5 / f), contrast(8.0 / f)
    assert close > 3 * far
