"""`plan scan`: next-best-view 3D scanning of a tall object (Palomeras et al. 2019, ALGORITHMS.md §3).

Candidate viewpoints are sampled in free water at least the safety distance from anything occupied or hidden
under a known surface, first in the band just beyond it (where a view sees the structure's faces from nearest),
over the whole region when nothing in the band is worth a view; each is scored by casting the scanner's rays
through the current map:

    u_i = (d_i w_d + f_i / max(f) w_f + ct_i / max(ct) w_ct) · ol_i

d_i the nearness to the vehicle, f_i the unknown voxels the view would reveal (frontier), ct_i the occupied
surface voxels it would see (contour following), ol_i the overlap with the explored map. The best reachable view
is taken (a straight leg when it is clear, else A* through safe voxels), its scan is integrated, and the loop
goes on. `observe` makes the scan: a simulated scanner in simulation, the map's own prediction offline."""

from __future__ import annotations

import heapq
from collections.abc import Callable
from dataclasses import dataclass, field

import numba
import numpy as np
from scipy import ndimage

from auvpost.mapping.voxels import VoxelMap, logodds
from auvpost.planning.check import resample
from auvpost.planning.config import PlanConfig
from auvpost.planning.dubins import route
from auvpost.planning.mission import Action, Mission, MissionElement, Motion
from auvpost.planning.raycast import dda_axis, dda_start

UNKNOWN, FREE, OCCUPIED, PREDICTED, PREDICTED_SIDE = 0, 1, 2, 3, 4  # PREDICTED: unknown, but a planned view will
# have seen it; PREDICTED_SIDE: where a planned view's ray will meet a structure's unseen side
MIN_OVERLAP = 0.1  # share of a view's rays that should land on known surface (registration of the scan)


@dataclass
class ScanGrid:
    """Dense state of the NBV region: unknown / free / occupied voxels, and the clearance of every voxel."""

    state: np.ndarray  # int8 [i, j, k]
    origin: np.ndarray  # world corner of voxel [0, 0, 0]
    resolution: float
    clearance: np.ndarray = field(default=None)  # m from any point of a voxel to the nearest unsafe voxel (at least)
    hidden: np.ndarray = field(default=None)  # bool: not known, under a known surface of its column (a structure)

    @classmethod
    def of(cls, vm: VoxelMap, lo: np.ndarray, hi: np.ndarray) -> ScanGrid:
        res = vm.resolution
        i0 = np.floor(lo / res).astype(np.int64)
        shape = tuple(np.ceil(hi / res).astype(np.int64) - i0 + 1)
        grid = cls(np.zeros(shape, np.int8), i0 * res, res)
        grid.refresh(vm)
        return grid

    def refresh(self, vm: VoxelMap) -> None:
        """State from the map; unknown voxels below a known surface of their column count as unsafe."""
        ijk, lo = vm.known_voxels()
        idx = ijk - np.round(self.origin / self.resolution).astype(np.int64)
        inside = np.all((idx >= 0) & (idx < self.state.shape), axis=1)
        self.state[:] = UNKNOWN
        sel, occ = idx[inside], lo[inside] > logodds(0.5)
        self.state[tuple(sel[~occ].T)] = FREE
        self.state[tuple(sel[occ].T)] = OCCUPIED
        self.update_clearance()

    def update_clearance(self) -> None:
        occ = self.state == OCCUPIED
        below_top = np.flip(np.maximum.accumulate(np.flip(occ, axis=2), axis=2), axis=2)  # under an occupied voxel
        self.hidden = below_top & ~occ & (self.state != FREE)
        unsafe = occ | self.hidden
        # conservative for any point of a voxel: centre-to-centre distance less two half diagonals
        self.clearance = ndimage.distance_transform_edt(~unsafe) * self.resolution - self.resolution * np.sqrt(3)

    def index(self, pts: np.ndarray) -> np.ndarray:
        return np.floor((np.asarray(pts, float) - self.origin) / self.resolution).astype(np.int64)

    def clearance_at(self, pts: np.ndarray) -> np.ndarray:
        idx = self.index(pts)
        inside = np.all((idx >= 0) & (idx < self.state.shape), axis=1)
        out = np.zeros(len(idx))
        out[inside] = self.clearance[tuple(idx[inside].T)]
        return out

    def centre(self, idx: np.ndarray) -> np.ndarray:
        return self.origin + (np.asarray(idx) + 0.5) * self.resolution


def scanner_directions(yaw: float, pitch: float, config: PlanConfig) -> np.ndarray:
    """(rays_h · rays_v, 3) world unit vectors of a scanner looking along (yaw, pitch)."""
    s, sc = config.sensors, config.scan
    az = np.deg2rad(np.linspace(-s.scanner_hfov_deg / 2, s.scanner_hfov_deg / 2, sc.rays_h)) + yaw
    el = np.deg2rad(np.linspace(-s.scanner_vfov_deg / 2, s.scanner_vfov_deg / 2, sc.rays_v)) + pitch
    a, e = np.meshgrid(az, el)
    return np.stack([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)], axis=-1).reshape(-1, 3)


@numba.njit(cache=True)
def _cast(state, hidden, origin, res, eye, dirs, max_range, stamp, mark, reveal):
    """(unknown voxels revealed, occupied voxels seen, rays ending on occupied) of one view; unknown voxels do not
    stop a ray, so a view facing a structure counts the unknown volume under its top. With reveal (the offline
    prediction of a scan) the unknown voxels crossed become PREDICTED, and the first hidden one (under a known top)
    PREDICTED_SIDE, which stops later rays as the side a real scan would have met there does."""
    n0, n1, n2 = state.shape
    unknown, surface, landed = 0, 0, 0
    for r in range(dirs.shape[0]):
        d = dirs[r]
        idx, step, t_max, t_delta = dda_start(eye, d, origin, res)
        t = 0.0
        while t <= max_range:
            i, j, k = idx[0], idx[1], idx[2]
            if i < 0 or j < 0 or k < 0 or i >= n0 or j >= n1 or k >= n2:
                break
            s = state[i, j, k]
            if s == 2:
                if stamp[i, j, k] != mark:
                    stamp[i, j, k] = mark
                    surface += 1
                landed += 1
                break
            if s == 4:
                break
            if s == 0:
                if stamp[i, j, k] != mark:
                    stamp[i, j, k] = mark
                    unknown += 1
                if reveal:
                    state[i, j, k] = 3
            if reveal and hidden[i, j, k]:
                state[i, j, k] = 4
                break
            a = dda_axis(t_max)
            t = t_max[a]
            idx[a] += step[a]
            t_max[a] += t_delta[a]
    return unknown, surface, landed


@numba.njit(cache=True)
def _astar(safe, start, goal):
    """Shortest 26-connected path of voxel indices through safe voxels (empty when there is none)."""
    n0, n1, n2 = safe.shape
    size = n0 * n1 * n2
    cost = np.full(size, np.inf)
    parent = np.full(size, -1, np.int64)
    s = (start[0] * n1 + start[1]) * n2 + start[2]
    gl = (goal[0] * n1 + goal[1]) * n2 + goal[2]
    cost[s] = 0.0
    heap = [(0.0, s)]
    while len(heap) > 0:
        f, u = heapq.heappop(heap)
        if u == gl:
            break
        ui, rem = u // (n1 * n2), u % (n1 * n2)
        uj, uk = rem // n2, rem % n2
        for di in range(-1, 2):
            for dj in range(-1, 2):
                for dk in range(-1, 2):
                    vi, vj, vk = ui + di, uj + dj, uk + dk
                    if (di == 0 and dj == 0 and dk == 0) or vi < 0 or vj < 0 or vk < 0 or vi >= n0 or vj >= n1 or vk >= n2:
                        continue
                    if not safe[vi, vj, vk]:
                        continue
                    v = (vi * n1 + vj) * n2 + vk
                    alt = cost[u] + np.sqrt(di * di + dj * dj + dk * dk)
                    if alt < cost[v]:
                        cost[v] = alt
                        parent[v] = u
                        h = np.sqrt((vi - goal[0]) ** 2 + (vj - goal[1]) ** 2 + (vk - goal[2]) ** 2)
                        heapq.heappush(heap, (alt + h, v))
    if parent[gl] < 0 and gl != s:
        return np.zeros((0, 3), np.int64)
    out = []
    v = gl
    while v != -1:
        out.append(v)
        v = parent[v]
    path = np.zeros((len(out), 3), np.int64)
    for i in range(len(out)):
        v = out[len(out) - 1 - i]
        path[i, 0], path[i, 1], path[i, 2] = v // (n1 * n2), (v % (n1 * n2)) // n2, v % n2
    return path


@dataclass
class View:
    position: np.ndarray
    yaw: float
    pitch: float
    utility: float
    frontier: int
    contour: int


@dataclass
class ScanRecord:
    views: int
    path_length_m: float
    coverage: float | None
    frontier: int


class NextBestView:
    """The NBV loop over one region of the map."""

    def __init__(self, grid: ScanGrid, targets: np.ndarray, config: PlanConfig, ground_z: float) -> None:
        self.grid, self.targets, self.config = grid, np.asarray(targets, float), config
        self.ground_z = ground_z  # a sampling floor for candidate depths
        self.rng = np.random.default_rng(config.scan.seed)
        self.stamp = np.zeros(grid.state.shape, np.int32)
        self.mark = 0

    def measure(self, eye: np.ndarray, yaw: float, pitch: float, *, reveal: bool = False) -> tuple[int, int, int]:
        self.mark += 1
        dirs = scanner_directions(yaw, pitch, self.config)
        g = self.grid
        return _cast(g.state, g.hidden, g.origin, g.resolution, np.asarray(eye, float), dirs,
                     self.config.sensors.scanner_range, self.stamp, self.mark, reveal)

    def aim(self, eye: np.ndarray) -> tuple[float, float]:
        """Look at the nearest target (an object's centre), pitch limited to ±45°."""
        d = self.targets - eye
        t = d[int(np.argmin(np.linalg.norm(d, axis=1)))]
        pitch = np.clip(np.arctan2(t[2], np.hypot(t[0], t[1])), -np.pi / 4, np.pi / 4)
        return float(np.arctan2(t[1], t[0])), float(pitch)

    def candidates(self, *, band: bool) -> list[tuple[np.ndarray, float, float]]:
        """Viewpoints in free water, at least the safety distance from anything unsafe; with band, also at most
        `scan.band` beyond it (where a view sees the structure's faces from nearest)."""
        sc, safety = self.config.scan, self.config.scan.safety_distance
        lo, hi = self.grid.origin, self.grid.origin + np.array(self.grid.state.shape) * self.grid.resolution
        farthest = safety + sc.band if band else np.inf
        out = []
        tries = 0
        while len(out) < sc.candidates and tries < 50 * sc.candidates:
            tries += 1
            p = self.rng.uniform(lo, hi)
            if p[2] < self.ground_z:
                continue
            # a voxel of margin: the view's own scan may show a surface a little nearer than the map did
            clearance = self.grid.clearance_at(p[None])[0]
            if clearance < safety + self.grid.resolution or clearance > farthest:
                continue
            if np.min(np.linalg.norm(self.targets - p, axis=1)) > self.config.sensors.scanner_range:
                continue
            out.append((p, *self.aim(p)))
        return out

    def score(self, here: np.ndarray, cands: list) -> list[View]:
        sc = self.config.scan
        m = np.array([self.measure(p, y, pt) for p, y, pt in cands], float).reshape(-1, 3)
        if len(m) == 0:
            return []
        rays = sc.rays_h * sc.rays_v
        dist = np.array([np.linalg.norm(p - here) for p, _, _ in cands])
        d = 1 - dist / max(dist.max(), 1e-9)
        f = m[:, 0] / max(m[:, 0].max(), 1)
        ct = m[:, 1] / max(m[:, 1].max(), 1)
        ol = np.minimum(1.0, m[:, 2] / rays / MIN_OVERLAP)
        u = (d * sc.w_d + f * sc.w_f + ct * sc.w_ct) * ol
        views = [View(p, y, pt, float(ui), int(fi), int(ci)) for (p, y, pt), ui, fi, ci in zip(cands, u, m[:, 0], m[:, 1])]
        return sorted(views, key=lambda v: -v.utility)

    def leg(self, a: np.ndarray, ha: float, view: View) -> np.ndarray | None:
        """A safe path from pose (a, heading ha) to the view: Dubins legs along a straight or A* corridor. When the
        last scan showed the vehicle nearer to a surface than the safety distance, the leg may start there but
        must not get any nearer."""
        g = self.grid
        c0 = float(g.clearance_at(a[None])[0])
        floor = min(self.config.scan.safety_distance, c0 - 1e-6)
        spacing = self.config.sample_spacing
        radius = self.config.scan.turn_radius

        def clear(p: np.ndarray, q: np.ndarray) -> bool:
            return bool(g.clearance_at(resample(np.array([p, q]), g.resolution / 2)).min() >= floor)

        corners = [a, view.position]
        if not clear(a, view.position):
            safe = g.clearance >= self.config.scan.safety_distance
            here = g.index(a[None])[0]
            if floor < self.config.scan.safety_distance:  # room to back off from where the vehicle is
                reach = self.config.scan.safety_distance
                r = int(np.ceil(reach / g.resolution)) + 1  # the cells within reach lie in this box around the vehicle
                lo, hi = np.maximum(here - r, 0), np.minimum(here + r + 1, safe.shape)
                box = np.indices(np.maximum(hi - lo, 0)).reshape(3, -1).T + lo
                near = tuple(box[np.linalg.norm(g.centre(box) - a, axis=1) <= reach].T)
                safe[near] |= g.clearance[near] >= floor
            cells = _astar(safe, here, g.index(view.position[None])[0])
            if len(cells) == 0:
                return None
            pts = [a] + [g.centre(c) for c in cells[1:-1]] + [view.position]
            corners, i = [pts[0]], 0  # keep the corners a straight line cannot skip
            while i < len(pts) - 1:
                j = len(pts) - 1
                while j > i + 1 and not clear(pts[i], pts[j]):
                    j -= 1
                corners.append(pts[j])
                i = j
        poses = [(*a, ha)]
        for p, q in zip(corners[1:-1], corners[2:]):
            poses.append((*p, float(np.arctan2(q[1] - p[1], q[0] - p[0]))))
        poses.append((*view.position, view.yaw))
        path = route(poses, radius, spacing)
        return path if g.clearance_at(path).min() >= floor else None

    def reachable(self, here: np.ndarray, heading: float, ranked: list[View]) -> tuple[View, np.ndarray] | None:
        """The best of the ten best views that sees something and has a safe leg, with its leg."""
        for view in ranked[:10]:
            if view.frontier == 0 and view.contour == 0:
                return None
            path = self.leg(here, heading, view)
            if path is not None:
                return view, path
        return None

    def run(self, start: np.ndarray, heading: float, observe: Callable[[View], None],
            coverage: Callable[[], float] | None = None) -> tuple[list[View], list[np.ndarray], list[ScanRecord]]:
        """Views until the best candidate, near the structure or anywhere, would reveal less than min_gain of what
        the best first one would, or max_views. `coverage` (a score in simulation) is only recorded after each
        view: nothing the loop decides depends on it."""
        sc = self.config.scan
        here, h = np.asarray(start, float), float(heading)
        views, legs, length = [], [], 0.0
        history = [ScanRecord(0, 0.0, coverage() if coverage else None, 0)]
        first_gain = None
        while len(views) < sc.max_views:
            chosen = None
            # the whole region only when the band near the structure has nothing left
            for band in (True, False) if sc.band > 0 else (False,):
                ranked = self.score(here, self.candidates(band=band))
                gain = max((v.frontier for v in ranked), default=0)
                first_gain = first_gain or gain
                if gain == 0 or gain < sc.min_gain * first_gain:
                    continue  # diminishing returns: no view here would reveal much of the unknown
                chosen = self.reachable(here, h, ranked)
                if chosen is not None:
                    break
            if chosen is None:
                break
            view, path = chosen
            observe(view)
            self.grid.update_clearance()
            views.append(view)
            legs.append(path)
            length += float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
            here, h = view.position, view.yaw
            history.append(ScanRecord(len(views), length, coverage() if coverage else None, view.frontier))
        return views, legs, history


def scan_mission(views: list[View], legs: list[np.ndarray], object_id: str | None, config: PlanConfig, frame: str) -> Mission:
    elements = []
    for v, path in zip(views, legs):
        direction = [float(np.cos(v.pitch) * np.cos(v.yaw)), float(np.cos(v.pitch) * np.sin(v.yaw)), float(np.sin(v.pitch))]
        elements.append(MissionElement(Motion.VIEW, path, Action.SCAN, object=object_id,
                                       view_direction=[round(c, 4) for c in direction]))
    return Mission("scan", frame, elements, config.vehicle.speed)


def scan_setup(vm, regions: list[dict], pc: PlanConfig) -> tuple[NextBestView, np.ndarray]:
    """The NBV loop over the objects' regions (grown by the scanner's range), and its start above the first."""
    lo = np.min([r["bbox_min"] for r in regions], axis=0) - pc.sensors.scanner_range
    hi = np.max([r["bbox_max"] for r in regions], axis=0) + pc.sensors.scanner_range
    lo[2] = min(r["bbox_min"][2] for r in regions) - 2.0
    hi[2] = max(r["bbox_max"][2] for r in regions) + pc.scan.safety_distance + 4.0
    grid = ScanGrid.of(vm, lo, hi)
    targets = np.array([[*((np.array(r["bbox_min"][:2]) + r["bbox_max"][:2]) / 2), (r["bbox_min"][2] + r["bbox_max"][2]) / 2]
                        for r in regions])
    ground = min(r["bbox_min"][2] for r in regions) + pc.scan.safety_distance
    nbv = NextBestView(grid, targets, pc, ground)
    first = regions[0]
    start = np.array([first["bbox_min"][0] - pc.scan.safety_distance, first["bbox_min"][1] - pc.scan.safety_distance,
                      first["bbox_max"][2] + pc.scan.safety_distance + 1.0])
    return nbv, start


def predicted_observer(nbv: NextBestView) -> Callable[[View], None]:
    """Offline planning: a view marks the unknown voxels its rays would cross as PREDICTED (still unknown, so still
    unsafe under a surface, but no longer frontier: the next view looks elsewhere), each ray up to the structure's
    side it would meet (PREDICTED_SIDE), behind which the structure's inside stays unknown."""
    def observe(view: View) -> None:
        nbv.measure(view.position, view.yaw, view.pitch, reveal=True)
    return observe
