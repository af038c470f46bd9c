"""A side-scan line from slant range to the seabed: bottom tracking, slant-range correction to ground range, and
gain normalisation (ALGORITHMS.md §2.1's first look at a site)."""

from __future__ import annotations

import warnings

import numpy as np
from scipy import ndimage

from auvpost.io.decode import ReturnDetector, first_returns


def bottom_track(profiles: np.ndarray, spacing: float, detector: ReturnDetector, *, smooth: int = 5,
                 window: int = 9) -> np.ndarray:
    """m: the altitude per ping from the first seabed return of its sides (pings, sides, samples; nadir first,
    `spacing` m of slant range per sample): the leading edge of each side's smoothed profile (first_returns, as
    along any sonar beam: past the blanking, above the water column's noise floor), the nearer of the two sides,
    then a running median over `window` pings (a fish or a sand wave does not lift the bottom for a ping).
    NaN where neither side has a return."""
    p = ndimage.uniform_filter1d(np.asarray(profiles, float), smooth, axis=-1)
    pings, sides, n = p.shape
    r, _ = first_returns(p.reshape(-1, n), (np.arange(n) + 0.5) * spacing, detector)
    altitude = np.min(r.reshape(pings, sides), axis=1)
    altitude[~np.isfinite(altitude)] = np.nan
    known = np.isfinite(altitude)
    if known.sum() == 0:
        return altitude
    filled = np.interp(np.arange(pings), np.flatnonzero(known), altitude[known])
    return ndimage.median_filter(filled, size=window, mode="nearest")


def ground_range(profiles: np.ndarray, spacing: float, altitude: np.ndarray, cell: float) -> np.ndarray:
    """(pings, sides, bins) intensities at ground ranges (b + ½) · cell: each ping's slant ranges r resampled at
    g = √(r² − H²), H its altitude (flat seabed); NaN past the slant range's reach."""
    pings, sides, n = profiles.shape
    reach = n * spacing
    g = (np.arange(int(np.ceil(reach / cell))) + 0.5) * cell
    out = np.full((pings, sides, len(g)), np.nan, np.float32)
    slant = (np.arange(n) + 0.5) * spacing
    for i in range(pings):
        r = np.sqrt(g ** 2 + altitude[i] ** 2)
        inside = r <= slant[-1]
        for k in range(sides):
            out[i, k, inside] = np.interp(r[inside], slant, profiles[i, k])
    return out


def normalise(ground: np.ndarray) -> np.ndarray:
    """The line's intensities over the median of each ground-range bin per side (the TVG and the beam pattern as
    the line itself shows them): the seabed near 1, shadows towards 0, highlights above."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # bins past every ping's reach are all NaN
        level = np.nanmedian(ground, axis=0, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(level > 0, ground / level, np.nan).astype(np.float32)
