"""Contacts: objects standing proud of the seabed, found in a normalised ground-range waterfall from their acoustic
shadow and the highlight in front of it; each one's height from the shadow's length, h = H · L / (R + L)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from auvpost.sidescan.config import SidescanConfig


@dataclass(frozen=True)
class Contact:
    side: str  # "port" | "starboard"
    ping: int  # row of the waterfall where the object's highlight is strongest
    ground_range: float  # m from nadir to the object's face (the highlight's centre)
    shadow_range: float  # m from nadir to the shadow's start, R
    shadow_length: float  # m, L
    height: float  # m, H · L / (R + L)
    along: float  # m: the shadow's extent along track
    score: float  # the shadow's depth × the highlight's contrast × √(shadow area, m²)


def find_contacts(norm: np.ndarray, altitude: np.ndarray, cell: float, along_spacing: np.ndarray,
                  config: SidescanConfig, sides: tuple[str, str]) -> list[Contact]:
    """Contacts in a normalised waterfall (pings, sides, ground bins of `cell` m; the seabed ≈ 1): connected
    regions darker than `config.shadow` (after a 3 × 3 median), of at least `min_shadow_area` m², past the
    `nadir` band, with cells brighter than `highlight` within 2 m before their near edge; along_spacing: m between
    pings."""
    shadow, highlight, nadir, merge = config.shadow, config.highlight, config.nadir, config.merge
    out: list[Contact] = []
    pings, _, bins = norm.shape
    g = (np.arange(bins) + 0.5) * cell
    reach = max(1, int(round(2.0 / cell)))
    for k, side in enumerate(sides):
        img = ndimage.median_filter(np.nan_to_num(norm[:, k], nan=1.0), size=3)
        valid = np.isfinite(norm[:, k])
        dark = (img < shadow) & valid & (g[None, :] > nadir)
        # one object's shadow, broken by speckle and by its own structure, is one region: gaps under `merge` m close
        step = float(np.median(along_spacing))
        dark = ndimage.binary_closing(dark, structure=np.ones((max(3, int(round(merge / step))) | 1,
                                                               max(3, int(round(merge / cell))) | 1)))
        labels, count = ndimage.label(dark)
        for region, sl in enumerate(ndimage.find_objects(labels), start=1):
            mask = labels[sl] == region
            rows = np.arange(sl[0].start, sl[0].stop)
            area = float((mask * along_spacing[rows, None]).sum() * cell)
            if area < config.min_shadow_area:
                continue
            near = np.array([np.argmax(m) if m.any() else -1 for m in mask]) + sl[1].start  # per row
            far = np.array([len(m) - 1 - np.argmax(m[::-1]) if m.any() else -1 for m in mask]) + sl[1].start
            lit, lit_rows, lit_g = [], [], []
            for row, a, b in zip(rows, near, far):
                if b < sl[1].start:
                    continue
                start = max(int(np.ceil(nadir / cell)), a - reach)  # the nadir band's glare is no highlight
                front = img[row, start:a]
                bright = np.flatnonzero(front > highlight)
                if len(bright):
                    lit.append(float(front[bright].mean()))
                    lit_rows.append(row)
                    lit_g.append(float(g[start + bright].mean()))
            if len(lit_rows) < max(2, 0.2 * len(rows)):
                continue  # a dark patch of seabed, not a shadow cast by something
            lit_rows = np.array(lit_rows)
            use = np.isin(rows, lit_rows)
            r_start = float(np.median(g[near[use]]))
            length = float(np.median(g[far[use]] - g[near[use]])) + cell
            h_alt = float(np.nanmedian(altitude[lit_rows]))
            height = h_alt * length / (r_start + length)
            if height < config.min_height:
                continue
            out.append(Contact(
                side=side, ping=int(lit_rows[np.argmax(lit)]), ground_range=float(np.median(lit_g)),
                shadow_range=r_start, shadow_length=length, height=height,
                along=float(along_spacing[rows].sum()),
                score=float((1.0 - img[sl][mask].mean()) * np.mean(lit) * np.sqrt(area)),
            ))
    return sorted(out, key=lambda c: -c.score)
