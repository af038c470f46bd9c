"""`auvpost sidescan`: the first look at a site from its side-scan lines — per line a slant-range-corrected,
gain-normalised waterfall; one georeferenced mosaic of all lines; the contacts standing proud of the seabed."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml
from PIL import Image
from scipy import ndimage

from auvpost.config import Config, as_dict
from auvpost.io.bag import DiveLog, find_log
from auvpost.io.errors import IngestError
from auvpost.io.exports import write_geotiff
from auvpost.io.geo import LocalGrid, Projection, utm_epsg
from auvpost.io.objects import load_objects
from auvpost.io.records import SidescanPing
from auvpost.io.workspace import StepResult, Workspace, atomic_path, write_json, write_text
from auvpost.io.xtf import XTF_SUFFIX, XtfFile
from auvpost.progress import progress
from auvpost.sidescan.contacts import Contact, find_contacts
from auvpost.sidescan.errors import SidescanError
from auvpost.sidescan.mosaic import Mosaic, sample_positions
from auvpost.sidescan.processing import bottom_track, ground_range, noise_floor, normalise, over_structure

STEP = "sidescan"
SIDES = ("port", "starboard")


def side_scan_lines(source: Path) -> list[Path]:
    """The lines of a survey: one .xtf file, every .xtf file in a folder (sorted by name), or a ROS dive log (its
    declared side-scan topic is one line)."""
    source = Path(source)
    if source.is_file() and source.suffix.lower() == XTF_SUFFIX:
        return [source]
    if source.is_dir():
        files = sorted(p for p in source.iterdir() if p.suffix.lower() == XTF_SUFFIX)
        if files:
            return files
    try:
        return [find_log(source)]
    except IngestError:
        raise IngestError(f"{source} is neither an .xtf file, a folder of them, nor a ROS dive log",
                          hint="give a side-scan line (.xtf), the folder of a survey's lines, or a log whose "
                               "side-scan topic ingest.custom declares") from None


def _read_pings(path: Path, config: Config) -> tuple[list[SidescanPing], bool]:
    """A line's pings (its samples are its waterfall: the product itself) and whether its fixes are lon / lat."""
    if path.suffix.lower() == XTF_SUFFIX:
        with XtfFile(path) as xtf:
            return list(xtf.pings()), xtf.geographic
    with DiveLog(path, options=config.ingest) as log:
        return list(log.sidescan()), True


@dataclass
class Line:
    """One line, processed: its fixes, the bottom track, the normalised ground-range waterfall, its contacts."""

    path: Path
    x: np.ndarray  # lon / easting per ping (NaN: no fix)
    y: np.ndarray
    heading: np.ndarray
    altitude: np.ndarray  # m, bottom track
    logged_altitude: np.ndarray
    depth: np.ndarray  # m, the sensor's below the surface
    spacing: float  # m of slant range per sample
    cell: float  # m per ground bin
    norm: np.ndarray  # (pings, 2, bins)
    geographic: bool
    contacts: list[Contact]


def process_line(path: Path, config: Config) -> Line:
    sc = config.sidescan
    pings, geographic = _read_pings(path, config)
    if not pings:
        raise IngestError(f"{path} holds no side-scan pings", hint="check that it is a side-scan line")
    n = min(min(len(p.port), len(p.starboard)) for p in pings)
    spacing = float(np.median([p.starboard_range / len(p.starboard) for p in pings]))
    profiles = np.stack([np.stack([p.port[:n], p.starboard[:n]]) for p in pings])
    x, y = _interpolated_fixes(np.array([p.t for p in pings]), np.array([p.x for p in pings]),
                               np.array([p.y for p in pings]))
    if not np.isfinite(x).any():
        raise IngestError(f"{path} has no navigation: none of its {len(pings)} pings has a fix",
                          hint="merge the vehicle's navigation into the XTF, or give a file that has it")
    altitude = bottom_track(profiles, spacing, config.ingest.returns)
    if not np.isfinite(altitude).any():
        raise SidescanError(f"{path}: no seabed return in any ping", hint="check the gain and ingest.returns")
    cell = sc.ground_cell or spacing
    norm, level = normalise(ground_range(profiles, spacing, altitude, cell))
    with np.errstate(invalid="ignore", divide="ignore"):
        noise = noise_floor(profiles, spacing, altitude, config.ingest.returns.blanking)[:, None] / level
    heading = _smoothed_heading(np.array([p.heading for p in pings]))
    along = _along_spacing(x, y, geographic)
    depth = np.array([p.depth for p in pings])
    seen = np.where(over_structure(altitude, depth, along, 3.0 * sc.max_extent)[:, None, None], np.nan, norm)
    contacts = find_contacts(seen, noise, altitude, heading, cell, along, sc, SIDES)
    return Line(path, x, y, heading, altitude, np.array([p.altitude for p in pings]), depth, spacing, cell, norm,
                geographic, contacts)


def _interpolated_fixes(t: np.ndarray, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The fixes with each run of repeated ones (a navigation slower than the pings) replaced by the positions
    interpolated in time between the runs' first pings; NaN (no fix) stays outside the fixes' span."""
    known = np.flatnonzero(np.isfinite(x) & np.isfinite(y))
    if len(known) < 2:
        return x, y
    new = known[np.concatenate([[True], (np.diff(x[known]) != 0) | (np.diff(y[known]) != 0)])]
    if len(new) < 2:
        return x, y
    inside = (t >= t[new[0]]) & (t <= t[new[-1]])
    xi = np.where(inside, np.interp(t, t[new], x[new]), np.nan)
    yi = np.where(inside, np.interp(t, t[new], y[new]), np.nan)
    tail = np.isfinite(x) & ~inside  # after the last new fix: hold it
    return np.where(tail, x, xi), np.where(tail, y, yi)


def _smoothed_heading(heading_deg: np.ndarray, window: int = 9) -> np.ndarray:
    """deg: the heading's running circular mean over `window` pings (the compass's jitter would fan the far range
    out ping by ping)."""
    a = np.deg2rad(heading_deg)
    c = ndimage.uniform_filter1d(np.cos(a), window, mode="nearest")
    s = ndimage.uniform_filter1d(np.sin(a), window, mode="nearest")
    return np.rad2deg(np.arctan2(s, c)) % 360.0


def _along_spacing(x: np.ndarray, y: np.ndarray, geographic: bool) -> np.ndarray:
    """m travelled from each ping to the next (the last repeats), from the fixes; the median where a fix is missing."""
    lat = np.nanmedian(y) if geographic else 0.0
    sx = 111_320.0 * np.cos(np.deg2rad(lat)) if geographic else 1.0
    sy = 110_540.0 if geographic else 1.0
    d = np.hypot(np.diff(x) * sx, np.diff(y) * sy)
    d = np.append(d, d[-1] if len(d) else 0.0)
    good = np.isfinite(d) & (d > 0)
    return np.where(good, d, np.median(d[good]) if good.any() else 0.1)


def run(source: Path, workspace: Workspace, config: Config, *, objects: Path | None = None,
        force: bool = False) -> StepResult:
    """Build WS/sidescan/ from a line or a folder of lines (skipped when they and the config are unchanged); with
    an object database, its objects matched to the contacts."""
    files = side_scan_lines(source)
    sc = config.sidescan
    cfg = {"ingest": as_dict(config.ingest), "sidescan": as_dict(sc)}
    models = load_objects(objects) if objects is not None else None
    if models is not None and config.ingest.origin is None:
        raise SidescanError(f"{objects} is in the dive's local frame, and nothing says where that frame lies",
                            hint="declare its origin as ingest.origin: [lon, lat] in the dive's auvpost.yaml")

    def build(out: Path) -> None:
        lines = []
        with progress("side-scan lines", total=len(files)) as advance:
            for f in files:
                lines.append(process_line(f, config))
                advance(1)
        geographic = {line.geographic for line in lines}
        if geographic == {False} and sc.crs is None:
            raise SidescanError("the lines' positions are x/y in metres of a CRS they do not name",
                                hint="give it with --crs EPSG:NNNN")
        lon = np.concatenate([line.x for line in lines])
        lat = np.concatenate([line.y for line in lines])
        projection = Projection(sc.crs or utm_epsg(float(np.nanmean(lon)), float(np.nanmean(lat))))
        if not projection.crs.is_projected:
            raise SidescanError(f"{sc.crs} is not a projected CRS", hint="give a projected one, e.g. a UTM zone")
        for line in lines:
            if line.geographic:  # true headings to the grid's, then the fixes onto it
                grid = projection.grid_heading(line.x, line.y, line.heading)
                line.heading = np.where(np.isfinite(grid), grid, line.heading)
                line.x, line.y = projection.to_map(line.x, line.y)
        reach = max(line.norm.shape[2] * line.cell for line in lines)
        east = np.concatenate([line.x for line in lines])
        north = np.concatenate([line.y for line in lines])
        lo = np.array([np.nanmin(east), np.nanmin(north)]) - reach
        hi = np.array([np.nanmax(east), np.nanmax(north)]) + reach
        mosaic = Mosaic(lo, hi, sc.mosaic_resolution)
        contacts = []
        for line in lines:
            _add_line(mosaic, line, sc.nadir)
            _write_waterfall(out / f"waterfall_{line.path.stem}.png", line.norm)
            for c in line.contacts:
                contacts.append(_contact_record(len(contacts) + 1, line, c, projection))
        contacts = merge_contacts(contacts, sc.merge, projection)
        grid = LocalGrid(*config.ingest.origin, crs=projection.crs.to_string()) if config.ingest.origin else None
        if models is not None:
            match_objects(contacts, models, grid.origin)
        if grid is not None:  # the contacts as an object database in the dive's frame: a-priori positions for map, plan
            write_text(out / "objects.yaml", yaml.safe_dump(contact_objects(contacts, grid.origin), sort_keys=False))
        write_geotiff(out / "mosaic.tif", mosaic.values, x0=mosaic.x0, y0=mosaic.y0, resolution=mosaic.resolution,
                      description="side-scan backscatter over the line's seabed level (normalised)", crs=projection.crs)
        write_json(out / "contacts.json", contacts)
        write_json(out / "summary.json", {
            "crs": projection.crs.to_string(), "lines": [_line_summary(line) for line in lines],
            "mosaic": {"x0": mosaic.x0, "y0": mosaic.y0, "resolution": mosaic.resolution,
                       "shape": list(mosaic.values.shape), "cells_filled": int(np.isfinite(mosaic.values).sum())},
            "contacts": len(contacts),
            "matched": None if models is None else {m.id: next((c["id"] for c in contacts if c["matched_object"] == m.id), None)
                                                    for m in models},
        })

    inputs = {f.name: f for f in files} | ({"objects": objects} if objects is not None else {})
    return workspace.run_step(STEP, inputs=inputs, config=cfg, build=build, force=force)


def contact_objects(contacts: list[dict], origin: np.ndarray) -> dict:
    """An objects.yaml (docs/objects.md) of the contacts in the local frame whose origin has the projected
    coordinates `origin`: each on the seabed under its ping (the sensor's depth plus its altitude), raised by half
    its height; its position σ half its along-track extent, at least 1 m (a contact is the face towards the
    sonar, the object's centre lies behind it); its heading unknown."""
    items = []
    for c in contacts:
        items.append({
            "id": c["id"], "type": "sidescan_contact",
            "position": [round(c["x"] - float(origin[0]), 3), round(c["y"] - float(origin[1]), 3),
                         round(-c["seabed_depth"] + c["height"] / 2, 3)],
            "position_sigma": round(max(1.0, c["along_track"] / 2), 3), "depth_sigma": round(max(0.5, c["height"] / 2), 3),
            "yaw_sigma_deg": 180.0, **({"matched_object": c["matched_object"]} if c["matched_object"] else {}),
        })
    return {"frame": "map", "objects": items}


def match_objects(contacts: list[dict], models: list, origin: np.ndarray) -> None:
    """Each a-priori object to the nearest contact within its gate — 3 σ of its position plus its reach (its CPs'
    farthest from its origin: a contact is the object's face towards the sonar, not its centre) — nearest pairs
    first, one contact per object; sets `matched_object` and `object_distance` (m) on the matched contacts.
    origin: the projected coordinates of the database's local frame origin."""
    pairs = []
    for m in models:
        reach = max((float(np.hypot(*p[:2])) for cps in m.cp_sets.values() for p in cps.values()), default=0.0)
        gate = 3.0 * m.position_sigma + reach
        for k, c in enumerate(contacts):
            d = float(np.hypot(c["x"] - origin[0] - m.position[0], c["y"] - origin[1] - m.position[1]))
            if d <= gate:
                pairs.append((d, m.id, k))
    objects_done, contacts_done = set(), set()
    for d, oid, k in sorted(pairs):
        if oid in objects_done or k in contacts_done:
            continue
        contacts[k]["matched_object"], contacts[k]["object_distance"] = oid, round(d, 3)
        objects_done.add(oid)
        contacts_done.add(k)


def _add_line(mosaic: Mosaic, line: Line, nadir: float) -> None:
    g = (np.arange(line.norm.shape[2]) + 0.5) * line.cell
    turn = np.abs((np.diff(line.heading, append=line.heading[-1]) + 180.0) % 360.0 - 180.0)
    # halfway to the neighbours, cell by cell: the track's step, or the far range's where the line turns
    spread = np.maximum(_along_spacing(line.x, line.y, geographic=False), g[-1] * np.deg2rad(turn))
    steps = max(2, int(np.ceil(np.percentile(spread, 95) / mosaic.resolution)) + 1)
    offsets = np.linspace(-0.5, 0.5, steps)[None, :] * spread[:, None]
    for k, side in enumerate(SIDES):
        px, py = sample_positions(line.x, line.y, line.heading, g, side, offsets)
        seen = np.where(g > nadir, line.norm[:, k], np.nan)  # the nadir's glare is no seabed
        mosaic.add(px, py, g, seen)


def _contact_record(number: int, line: Line, c: Contact, projection: Projection) -> dict:
    """A contact as contacts.json lists it: where in the file (ping, channel, slant sample), where on Earth."""
    k = c.ping
    x = line.x[k]
    y = line.y[k]
    i = k
    if not np.isfinite(x):  # the nearest ping with a fix
        fixed = np.flatnonzero(np.isfinite(line.x))
        i = int(fixed[np.argmin(np.abs(fixed - k))])
        x, y = line.x[i], line.y[i]
    px, py = sample_positions(np.array([x]), np.array([y]), np.array([line.heading[i]]), np.array([c.ground_range]),
                              c.side, np.zeros((1, 1)))
    cx, cy = float(px.ravel()[0]), float(py.ravel()[0])
    lon, lat = projection.to_geographic(cx, cy)
    slant = np.hypot(c.ground_range, line.altitude[k])
    logged = line.logged_altitude[k]
    seabed = line.depth[k] + (logged if np.isfinite(logged) and logged > 0 else line.altitude[k])
    return {
        "id": f"contact_{number}", "file": line.path.name, "ping": int(k), "channel": c.side,
        "sample": int(np.clip(np.floor(slant / line.spacing), 0, None)), "x": round(cx, 3), "y": round(cy, 3),
        "lat": round(float(lat), 8), "lon": round(float(lon), 8), "height": round(c.height, 3),
        "ground_range": round(c.ground_range, 3), "shadow_length": round(c.shadow_length, 3),
        "along_track": round(c.along, 3), "seabed_depth": round(float(seabed), 3), "score": round(c.score, 4),
        "complete": c.complete, "matched_object": None,
        "_look": (float(x), float(y), float(line.heading[i]), c.side, c.near_range),
    }


def merge_contacts(contacts: list[dict], distance: float, projection: Projection) -> list[dict]:
    """One contact per object: looks of other pings, sides or lines within `distance` m plus half the two looks'
    along-track extents (their footprints overlap) of a stronger one are the same object seen again. The strongest
    look names it (file, ping, channel, sample); its height is the median of the looks whose shadow ends inside the
    swath (else the largest, a lower bound); seen `looks` times; renumbered by score. Its place is fitted to the
    looks (place_object)."""
    groups: list[list[dict]] = []
    for c in sorted(contacts, key=lambda c: -c["score"]):
        for group in groups:
            k = group[0]
            if np.hypot(c["x"] - k["x"], c["y"] - k["y"]) <= distance + 0.5 * (c["along_track"] + k["along_track"]):
                group.append(c)
                break
        else:
            groups.append([c])
    kept = []
    for i, group in enumerate(groups, start=1):
        x, y = place_object(group) if len(group) > 1 else (group[0]["x"], group[0]["y"])
        lon, lat = projection.to_geographic(x, y)
        complete = [c["height"] for c in group if c["complete"]]
        height = float(np.median(complete)) if complete else max(c["height"] for c in group)
        record = {**group[0], "id": f"contact_{i}", "x": round(x, 3), "y": round(y, 3), "lat": round(float(lat), 8),
                  "lon": round(float(lon), 8), "height": round(height, 3), "looks": len(group)}
        del record["complete"], record["_look"]
        kept.append(record)
    return kept


def place_object(looks: list[dict]) -> tuple[float, float]:
    """The object's centre from its looks, by weighted least squares over the centre c and the object's half-width
    w: each look's ping lies on the object's along-track middle, f · (c − p) = 0, and its near top edge at w short
    of the centre across track, u · (c − p) = near + w (f the ping's heading, u towards the object, p its fix). The
    near edge is the robust part of a look: a flat top seen at grazing is as dark as the shadow behind it, so the
    far edge may be read short. Looks from opposite sides fix w; from one side only, w is half the shadow's
    along-track extent (a prior that only then decides). Weights: score / range² (a look's place degrades with
    range: the beam widens along track, a raised edge lays over further)."""
    rows, rhs, weights = [], [], []
    for c in looks:
        x0, y0, heading, side, near = c["_look"]
        h = np.deg2rad(heading)
        f = np.array([np.sin(h), np.cos(h)])
        u = np.array([np.cos(h), -np.sin(h)]) * (1.0 if side == "starboard" else -1.0)
        p = np.array([x0, y0])
        w = c["score"] / max(c["ground_range"], 1.0) ** 2
        rows += [[*f, 0.0], [*u, -1.0]]
        rhs += [f @ p, u @ p + near]
        weights += [w, w]
    prior = 1e-3 * sum(weights)
    rows.append([0.0, 0.0, 1.0])
    rhs.append(0.5 * float(np.median([c["along_track"] for c in looks])))
    weights.append(prior)
    sw = np.sqrt(np.array(weights))[:, None]
    solution, *_ = np.linalg.lstsq(np.array(rows) * sw, np.array(rhs) * sw[:, 0], rcond=None)
    return float(solution[0]), float(solution[1])


def _line_summary(line: Line) -> dict:
    return {"file": line.path.name, "pings": len(line.x), "fixes": int(np.isfinite(line.x).sum()),
            "slant_sample_m": round(line.spacing, 5), "ground_cell_m": round(line.cell, 5),
            "altitude_m": {"min": round(float(np.nanmin(line.altitude)), 3),
                           "median": round(float(np.nanmedian(line.altitude)), 3),
                           "max": round(float(np.nanmax(line.altitude)), 3)},
            "logged_altitude_median_m": (round(float(np.nanmedian(line.logged_altitude)), 3)
                                         if np.isfinite(line.logged_altitude).any() else None),
            "contacts": len(line.contacts)}


def _to_8bit(norm: np.ndarray) -> np.ndarray:
    """Normalised intensities (the seabed ≈ 1) to 8 bits: 0 → black, 3 and above → white; no data black."""
    return (np.clip(np.nan_to_num(norm, nan=0.0) / 3.0, 0.0, 1.0) * 255).astype(np.uint8)


def _write_waterfall(path: Path, norm: np.ndarray) -> None:
    """The line's waterfall: port (far range left) | starboard, first ping on top."""
    image = np.hstack([norm[:, 0, ::-1], norm[:, 1]])
    with atomic_path(path) as tmp:
        Image.fromarray(_to_8bit(image)).save(tmp, format="PNG")
