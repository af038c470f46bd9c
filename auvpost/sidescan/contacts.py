"""Contacts: objects standing proud of the seabed, found in a normalised ground-range waterfall from their acoustic
shadow and the highlight in front of it; each look's height and edges from the slant-range geometry of both."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from auvpost.sidescan.config import SidescanConfig


@dataclass(frozen=True)
class Contact:
    side: str  # "port" | "starboard"
    ping: int  # row of the waterfall at the middle of the object's shadow along track
    ground_range: float  # m from nadir to the object's centre: halfway between its near and far top edges
    shadow_range: float  # m: ground range of the shadow's start as the waterfall shows it (laid over)
    shadow_length: float  # m: the shadow's length on the waterfall
    height: float  # m, from the shadow's slant ranges: h = H · (1 − r_start / r_end)
    along: float  # m: the shadow's extent along track
    score: float  # the shadow's depth × the highlight's contrast × √(shadow area, m²)
    complete: bool  # the shadow ends before the swath does (else its height is a lower bound)
    near_range: float  # m from nadir to the object's near top edge


def find_contacts(norm: np.ndarray, noise: np.ndarray, altitude: np.ndarray, heading: np.ndarray, cell: float,
                  along_spacing: np.ndarray, config: SidescanConfig, sides: tuple[str, str]) -> list[Contact]:
    """Contacts in a normalised waterfall (pings, sides, ground bins of `cell` m; the seabed ≈ 1): connected
    regions of acoustic shadow — darker than twice the noise floor (`noise`, per side and bin, normalised alike)
    and than `config.shadow`, after a 3 × 3 median — of at least `min_shadow_area` m², past the `nadir` band,
    with cells brighter than `highlight` before their near edge; along_spacing: m between pings. A surface seen
    at grazing (a flat top) is dim but above the noise: it is no shadow. A look on a turn (the heading, deg,
    changing by more than `max_turn` over its pings) smears its shadow across the fan and is left out.

    The geometry is the slant range's, with the seabed flat at the ping's altitude H: the shadow starts at the
    slant range r₁ of the object's far top edge and ends at r₂ where the ray over that edge meets the seabed, so
    h = H (1 − r₁ / r₂), and the far edge lies at ground range √(r₁² − (H − h)²); the highlight starts at the near
    top edge's slant range r₀, at √(r₀² − (H − h)²). The waterfall's flat-seabed ground ranges lay the raised
    edges over towards nadir, which is why neither is read off it directly."""
    shadow, highlight, nadir, merge = config.shadow, config.highlight, config.nadir, config.merge
    out: list[Contact] = []
    pings, _, bins = norm.shape
    g = (np.arange(bins) + 0.5) * cell
    for k, side in enumerate(sides):
        img = ndimage.median_filter(np.nan_to_num(norm[:, k], nan=1.0), size=3)
        lit_profile = ndimage.uniform_filter(img, (5, max(1, int(round(0.15 / cell)))))
        valid = np.isfinite(norm[:, k])
        last = np.where(valid.any(axis=1), bins - 1 - np.argmax(valid[:, ::-1], axis=1), -1)  # per ping
        limit = np.minimum(shadow, 2.0 * np.nan_to_num(noise[k], nan=shadow))
        dark = (img < limit[None, :]) & valid & (g[None, :] > nadir)
        # one object's shadow, broken by speckle and by its own structure, is one region: gaps under `merge` m close
        step = float(np.median(along_spacing))
        box = (max(3, int(round(merge / step))) | 1, max(3, int(round(merge / cell))) | 1)
        # a closing by a rectangle is separable: running maxima then minima (scipy's binary_closing is 20 × slower)
        dark = ndimage.minimum_filter(ndimage.maximum_filter(dark.astype(np.uint8), box, mode="constant", cval=0),
                                      box, mode="constant", cval=1).astype(bool)
        labels, count = ndimage.label(dark)
        first_bin = int(np.ceil(nadir / cell))  # the nadir band's glare is no highlight
        window = max(1, int(round(config.max_extent / cell)))
        gap = max(1, int(round(merge / cell)))
        for region, sl in enumerate(ndimage.find_objects(labels), start=1):
            mask = labels[sl] == region
            rows = np.arange(sl[0].start, sl[0].stop)
            area = float((mask * along_spacing[rows, None]).sum() * cell)
            if area < config.min_shadow_area:
                continue
            near = np.array([np.argmax(m) if m.any() else -1 for m in mask]) + sl[1].start  # per row
            far = np.array([len(m) - 1 - np.argmax(m[::-1]) if m.any() else -1 for m in mask]) + sl[1].start
            lit, lit_rows, lit_start = [], [], []
            for row, a, b in zip(rows, near, far):
                if b < sl[1].start:
                    continue
                # the highlight: the bright cells nearest the shadow (the object's lit faces, averaged over 5 pings
                # and 15 cm so that speckle is none), joined over gaps under `merge` (a dim top between a lid's
                # face and the slab's), within `max_extent` before the shadow; its nadir end is the near edge
                before = lit_profile[row, max(first_bin, a - window):a][::-1] > highlight
                bright = np.flatnonzero(before)
                if not len(bright):
                    continue
                breaks = np.flatnonzero(np.diff(bright) > gap)
                end = bright[breaks[0]] if len(breaks) else bright[-1]
                cluster = lit_profile[row, a - 1 - end:a - bright[0]]
                lit.append(float(cluster[cluster > highlight].mean()))
                lit_rows.append(row)
                lit_start.append(float(g[a - 1 - end]))
            if len(lit_rows) < max(2, 0.2 * len(rows)):
                continue  # a dark patch of seabed, not a shadow cast by something
            lit_rows = np.array(lit_rows)
            turn = np.abs((heading[lit_rows] - heading[lit_rows[0]] + 180.0) % 360.0 - 180.0).max()
            if turn > config.max_turn:
                continue
            use = np.isin(rows, lit_rows)
            h_alt = altitude[lit_rows].astype(float)
            r1 = np.hypot(g[near[use]] - 0.5 * cell, h_alt)
            r2 = np.hypot(g[far[use]] + 0.5 * cell, h_alt)
            height = float(np.median(h_alt * (1.0 - r1 / r2)))
            if height < config.min_height:
                continue
            raised = np.maximum(h_alt - height, 0.0)
            far_edge = np.sqrt(np.maximum(r1 ** 2 - raised ** 2, 0.0))
            near_edge = np.sqrt(np.maximum(np.hypot(np.array(lit_start) - 0.5 * cell, h_alt) ** 2 - raised ** 2, 0.0))
            middle = int(round(0.5 * (lit_rows[0] + lit_rows[-1])))
            out.append(Contact(
                side=side, ping=middle, ground_range=float(np.median(0.5 * (near_edge + far_edge))),
                shadow_range=float(np.median(g[near[use]])),
                shadow_length=float(np.median(g[far[use]] - g[near[use]])) + cell, height=height,
                along=float(along_spacing[rows].sum()),
                score=float((1.0 - img[sl][mask].mean()) * np.mean(lit) * np.sqrt(area)),
                complete=bool(np.median(far[use] < last[lit_rows] - 1) > 0.5),
                near_range=float(np.median(near_edge)),
            ))
    return sorted(out, key=lambda c: -c.score)
