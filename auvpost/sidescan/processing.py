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
    along any sonar beam: past the blanking, above the water column's noise floor), the farther of the two sides
    (a structure beside the track returns first on its side; the seabed under the vehicle is the farther), then a
    running median over `window` pings (a fish or a sand wave does not lift the bottom for a ping).
    NaN where neither side has a return."""
    p = ndimage.uniform_filter1d(np.asarray(profiles, float), smooth, axis=-1)
    pings, sides, n = p.shape
    r, _ = first_returns(p.reshape(-1, n), (np.arange(n) + 0.5) * spacing, detector)
    r = np.where(np.isfinite(r), r, -np.inf).reshape(pings, sides)
    altitude = np.max(r, axis=1)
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


def normalise(ground: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The line's intensities over the median of each ground-range bin per side (the TVG and the beam pattern as
    the line itself shows them): the seabed near 1, shadows towards 0, highlights above; and that level
    (sides, bins)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # bins past every ping's reach are all NaN
        level = np.nanmedian(ground, axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(level > 0, ground / level, np.nan).astype(np.float32), level


def noise_floor(profiles: np.ndarray, spacing: float, altitude: np.ndarray, blanking: float) -> np.ndarray:
    """(sides,): each side's noise level, the median sample of the water column (past the blanking, short of
    0.8 of the altitude, where no echo has come back yet) — what an acoustic shadow holds."""
    slant = (np.arange(profiles.shape[2]) + 0.5) * spacing
    column = (slant[None, :] > blanking) & (slant[None, :] < 0.8 * np.nan_to_num(altitude, nan=0.0)[:, None])
    out = []
    for k in range(profiles.shape[1]):
        samples = profiles[:, k][column]
        out.append(float(np.median(samples)) if samples.size else 0.0)
    return np.array(out)


def over_structure(altitude: np.ndarray, depth: np.ndarray, along: np.ndarray, window: float) -> np.ndarray:
    """Pings whose nadir is on a structure, not the seabed: the seabed's depth (the sensor's depth plus the
    altitude; the altitude alone where no depth is logged) shallower than its running upper quartile over `window`
    m of track (structures only ever raise it) by over a tenth of the altitude (at least 0.5 m). Their flat-seabed
    geometry is wrong by the structure's height, so their shadows place nothing."""
    seabed = np.where(np.isfinite(depth), depth, 0.0) + altitude
    pings = max(3, int(round(window / max(float(np.median(along)), 1e-3))) | 1)
    known = np.isfinite(seabed)
    if known.sum() < 3:
        return np.zeros(len(altitude), bool)
    filled = np.interp(np.arange(len(seabed)), np.flatnonzero(known), seabed[known])
    trend = ndimage.percentile_filter(filled, 75, size=pings, mode="nearest")
    return known & (trend - filled > np.maximum(0.5, 0.1 * altitude))
