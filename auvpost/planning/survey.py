"""`plan survey`: rectangular meanders (lawnmower) over a polygon with forbidden zones, with the fewest turns."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from shapely import affinity, contains_xy
from shapely.geometry import LineString, MultiLineString, Point, Polygon, box
from shapely.ops import unary_union

from auvpost.planning.config import PlanConfig
from auvpost.planning.dubins import route, shortest
from auvpost.planning.errors import PlanningError
from auvpost.planning.mission import Action, Mission, MissionElement, Motion


def swath_width(config: PlanConfig) -> float:
    return 2 * config.survey.altitude * np.tan(np.deg2rad(config.sensors.mbes_swath_deg / 2))


@dataclass(frozen=True)
class Track:
    a: np.ndarray  # (2,) start, world m
    b: np.ndarray  # (2,) end


def turn_reach(radius: float, spacing: float) -> float:
    """How far beyond a track's end the shortest turn onto the next track (spacing away, opposite heading) goes."""
    if radius <= 0:
        return 0.0
    pts = shortest((0.0, 0.0, 0.0), (0.0, spacing, np.pi), radius).sample(radius / 20)
    return float(pts[:, 0].max()) + radius / 20


def _track_offsets(height: float, width: float, spacing: float) -> np.ndarray:
    """Lateral offsets (from the polygon's lower edge) of the fewest tracks whose swaths cover [0, height]."""
    if height <= width:
        return np.array([height / 2])
    n = int(np.ceil((height - width) / spacing - 1e-9)) + 1
    return np.linspace(width / 2, height - width / 2, n)


def track_count(polygon: Polygon, angle: float, width: float, spacing: float) -> int:
    rot = affinity.rotate(polygon, -angle, origin=(0, 0), use_radians=True)
    _, y0, _, y1 = rot.bounds
    return len(_track_offsets(y1 - y0, width, spacing))


def sweep_angles(polygon: Polygon) -> list[float]:
    """Candidate track directions: along each edge of the convex hull (the minimum width of a convex polygon is
    measured across one of its edges, so one of these gives the fewest tracks)."""
    hull = np.asarray(polygon.convex_hull.exterior.coords)
    d = np.diff(hull, axis=0)
    return sorted({round(float(np.arctan2(dy, dx) % np.pi), 9) for dx, dy in d if np.hypot(dx, dy) > 1e-9})


def _intervals(geom) -> list[tuple[float, float]]:
    if geom.is_empty:
        return []
    lines = geom.geoms if isinstance(geom, MultiLineString) else [geom] if isinstance(geom, LineString) else \
        [g for g in getattr(geom, "geoms", []) if isinstance(g, LineString)]
    return sorted((min(c[0] for c in ln.coords), max(c[0] for c in ln.coords)) for ln in lines if ln.length > 1e-6)


def meander_tracks(polygon: Polygon, keep_out, angle: float, width: float, spacing: float) -> list[list[Track]]:
    """Tracks per boustrophedon cell: each track spans the polygon across its whole swath, minus the keep-out
    zones on its centre line. A cell is a run of neighbouring lines with the same number of overlapping pieces; a
    change in that number (a zone begins or ends, the polygon forks) starts new cells."""
    rot = affinity.rotate(polygon, -angle, origin=(0, 0), use_radians=True)
    rot_out = affinity.rotate(keep_out, -angle, origin=(0, 0), use_radians=True) if keep_out is not None else None
    x0, y0, x1, y1 = rot.bounds
    c, s = np.cos(angle), np.sin(angle)
    back = lambda x, y: np.array([c * x - s * y, s * x + c * y])  # noqa: E731
    cells: list[list[Track]] = []
    open_cells: list[int] = []
    prev: list[tuple[float, float]] = []
    for off in _track_offsets(y1 - y0, width, spacing):
        y = y0 + off
        band = rot.intersection(box(x0 - 1, y - width / 2 + 1e-6, x1 + 1, y + width / 2 - 1e-6))
        parts = [band] if isinstance(band, Polygon) else list(getattr(band, "geoms", []))
        pieces: list[tuple[float, float]] = []
        for lo, hi in sorted((p.bounds[0], p.bounds[2]) for p in parts if p.area > 1e-9):
            line = LineString([(lo, y), (hi, y)])
            pieces += _intervals(line.difference(rot_out) if rot_out is not None else line)
        same = len(pieces) == len(prev) and all(a < d and c_ < b for (a, b), (c_, d) in zip(pieces, prev))
        if not same:
            open_cells = list(range(len(cells), len(cells) + len(pieces)))
            cells += [[] for _ in pieces]
        for k, (a, b) in zip(open_cells, pieces):
            cells[k].append(Track(back(a, y), back(b, y)))
        prev = pieces
    return [cell for cell in cells if cell]


def _toward(p: np.ndarray, q: np.ndarray, default: float) -> float:
    d = np.asarray(q, float) - np.asarray(p, float)
    return float(np.arctan2(d[1], d[0])) if np.hypot(d[0], d[1]) > 1e-6 else default


def _detour(a: np.ndarray, b: np.ndarray, keep_out, margin: float) -> list[np.ndarray]:
    """Waypoints from a to b around the keep-out zones (shortest path over the zones' buffered corners)."""
    if keep_out is None or LineString([a, b]).intersection(keep_out).length < 1e-6:
        return [a, b]
    zone = keep_out.buffer(margin, join_style="mitre")
    geoms = zone.geoms if hasattr(zone, "geoms") else [zone]
    corners = [np.asarray(c) for g in geoms for c in list(g.exterior.coords)[:-1]]
    nodes = [a, b] + corners
    n = len(nodes)
    free = np.full((n, n), np.inf)
    for i in range(n):
        for j in range(i + 1, n):
            if LineString([nodes[i], nodes[j]]).intersection(keep_out).length < 1e-6:
                free[i, j] = free[j, i] = float(np.linalg.norm(nodes[i] - nodes[j]))
    dist, prev = np.full(n, np.inf), np.full(n, -1)
    dist[0], done = 0.0, np.zeros(n, bool)
    for _ in range(n):  # Dijkstra on the visibility graph
        u = int(np.argmin(np.where(done, np.inf, dist)))
        if not np.isfinite(dist[u]):
            break
        done[u] = True
        alt = dist[u] + free[u]
        better = alt < dist
        dist[better], prev[better] = alt[better], u
    if not np.isfinite(dist[1]):
        raise PlanningError("no way around the forbidden zones between two tracks", hint="check the zones")
    out, k = [], 1
    while k != -1:
        out.append(nodes[k])
        k = int(prev[k])
    return out[::-1]


def _cell_order(cells: list[list[Track]], start: np.ndarray) -> list[Track]:
    """Cells one after the other, each as a meander entered at the end nearest to where the vehicle is."""
    left = list(range(len(cells)))
    here, out = start, []
    while left:
        options = []
        for k in left:
            for tracks in (cells[k], cells[k][::-1]):
                for flip in (False, True):
                    entry = tracks[0].b if flip else tracks[0].a
                    options.append((float(np.linalg.norm(entry - here)), k, tracks, flip))
        _, k, tracks, flip = min(options, key=lambda o: o[:2])
        for i, t in enumerate(tracks):
            out.append(t if (i % 2 == 0) != flip else Track(t.b, t.a))
        here = out[-1].b
        left.remove(k)
    return out


def plan_survey(polygon: Polygon, *, config: PlanConfig, z: float, start: np.ndarray, finish: np.ndarray,
                forbidden: list[Polygon] = (), frame: str = "map", width: float | None = None,
                action: Action = Action.MBES_SURVEY) -> Mission:
    """The meander with the fewest tracks (and, among those, the shortest) that covers polygon with a sensor swath
    of `width` (default: the MBES swath at the survey altitude)."""
    width = swath_width(config) if width is None else width
    spacing = width * (1 - config.survey.overlap)
    if spacing <= 0:
        raise PlanningError(f"overlap {config.survey.overlap} leaves no track spacing", hint="use an overlap below 1")
    v = config.vehicle
    keep_out = unary_union([zone.buffer(v.safety_distance) for zone in forbidden]) if forbidden else None
    # tracks stop short of the keep-out zone by as far as a turn onto the next track reaches beyond a track's end
    track_out = keep_out.buffer(turn_reach(v.turn_radius, spacing)) if keep_out is not None else None
    if keep_out is not None and keep_out.contains(Point(start)):
        raise PlanningError("the start lies in a forbidden zone", hint="move --start")
    best = None
    for angle in sweep_angles(polygon):
        cells = meander_tracks(polygon, track_out, angle, width, spacing)
        n = sum(len(c) for c in cells)
        length = sum(float(np.linalg.norm(t.b - t.a)) for c in cells for t in c)
        key = (n, length)
        if best is None or key < best[0]:
            best = (key, angle, cells)
    if best is None or not best[2]:
        raise PlanningError("the polygon leaves no survey track outside the forbidden zones", hint="check the zones")
    cells = best[2]
    ordered = _cell_order(cells, np.asarray(start, float))
    spacing_m = config.sample_spacing

    def clear(path: np.ndarray) -> bool:
        return keep_out is None or LineString(path[:, :2]).intersection(keep_out).length < 1e-6

    def transit(p: np.ndarray, hp: float, q: np.ndarray, hq: float) -> list[MissionElement]:
        """Dubins legs from pose to pose around the keep-out zones: through the zones' corners, pushed out until the
        legs clear, or turning away first through a pose set back behind the start (a turn at a zone's edge)."""
        if np.linalg.norm(q - p) < 1e-6 and abs(np.angle(np.exp(1j * (hq - hp)))) < 1e-6:
            return []
        options = []
        for margin in (1.0 + v.turn_radius, 2.0 + 2 * v.turn_radius, 3.0 + 3 * v.turn_radius):
            via = _detour(p, q, keep_out, margin)
            options.append([(*p, z, hp)] + [(*a, z, _toward(a, b, hp)) for a, b in zip(via[1:-1], via[2:])] + [(*q, z, hq)])
        back = -np.array([np.cos(hp), np.sin(hp)])
        for k in (1.0, 2.0, 3.0):
            c = (p + q) / 2 + back * k * max(v.turn_radius, 1.0)
            options.append([(*p, z, hp), (*c, z, _toward(p, q, hp)), (*q, z, hq)])
        paths = [route(poses, v.turn_radius, spacing_m) for poses in options]
        lengths = [float(np.linalg.norm(np.diff(pt, axis=0), axis=1).sum()) for pt in paths]
        ranked = sorted(range(len(paths)), key=lambda i: (not clear(paths[i]), lengths[i]))
        return [MissionElement(Motion.TRANSIT, paths[ranked[0]])]

    elements: list[MissionElement] = []
    here, h_here = np.asarray(start, float), _toward(np.asarray(start, float), ordered[0].a, _toward(ordered[0].a, ordered[0].b, 0.0))
    for t in ordered:
        h = _toward(t.a, t.b, 0.0)
        elements += transit(here, h_here, t.a, h)
        elements.append(MissionElement(Motion.TRACK, route([(*t.a, z, h), (*t.b, z, h)], v.turn_radius, spacing_m),
                                       action))
        here, h_here = t.b, h
    finish = np.asarray(finish, float)
    elements += transit(here, h_here, finish, _toward(here, finish, h_here))
    return Mission("survey", frame, elements, v.speed)


def survey_coverage(mission: Mission, polygon: Polygon, forbidden: list[Polygon], width: float, *, step: float = 0.5) -> float:
    """Share of the polygon (less the forbidden zones) within half a swath across some survey track."""
    area = polygon.difference(unary_union(forbidden)) if forbidden else polygon
    x0, y0, x1, y1 = area.bounds
    gx, gy = np.meshgrid(np.arange(x0 + step / 2, x1, step), np.arange(y0 + step / 2, y1, step))
    inside = contains_xy(area, gx.ravel(), gy.ravel())
    px, py = gx.ravel()[inside], gy.ravel()[inside]
    covered = np.zeros(len(px), bool)
    for e in mission.elements:
        if e.motion is not Motion.TRACK:
            continue
        a, b = e.path[0, :2], e.path[-1, :2]
        d = b - a
        length = float(np.hypot(*d))
        u = d / length
        along = (px - a[0]) * u[0] + (py - a[1]) * u[1]
        across = -(px - a[0]) * u[1] + (py - a[1]) * u[0]
        covered |= (along >= 0) & (along <= length) & (np.abs(across) <= width / 2 + 1e-9)
    return float(covered.mean()) if len(covered) else 0.0
