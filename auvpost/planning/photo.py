"""`plan photo`: information-biased RRT photo passes over the information map (Viswanathan 2017, ALGORITHMS.md §3):
nodes grow towards high-information cells, every edge is a Dubins path (the turn radius holds by construction) at
a constant depth above the object, unsafe edges are dropped, and a new node is re-parented to its grandparent
when that gathers more information per metre. A path's score is the information of the unique discretised
states it visits (footprint cell × heading bin)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage
from shapely import contains_xy
from shapely.geometry import box

from auvpost.mapping.terrain import Grid
from auvpost.planning.config import PlanConfig
from auvpost.planning.dubins import sample_3d, shortest
from auvpost.planning.environment import Environment
from auvpost.planning.mission import Action, Mission, MissionElement, Motion
from auvpost.planning.survey import plan_survey


@dataclass
class InfoField:
    """Information seen from each cell: the information map averaged over the camera's footprint."""

    grid: Grid
    seen: np.ndarray  # footprint-averaged information per cell
    yaw_bins: int

    @classmethod
    def build(cls, info: Grid, footprint_halfwidth: float, yaw_bins: int) -> InfoField:
        values = np.nan_to_num(info.values, nan=0.0)
        size = max(1, int(round(2 * footprint_halfwidth / info.resolution)))
        return cls(info, ndimage.uniform_filter(values, size=size, mode="constant"), yaw_bins)

    def states(self, pts: np.ndarray) -> np.ndarray:
        """Discretised states (flat cell index · yaw_bins + heading bin) of path samples (N, ≥4: x, y, z, heading)."""
        g = self.grid
        col = np.clip(np.floor((pts[:, 0] - g.x0) / g.resolution).astype(np.int64), 0, self.seen.shape[1] - 1)
        row = np.clip(np.floor((pts[:, 1] - g.y0) / g.resolution).astype(np.int64), 0, self.seen.shape[0] - 1)
        yaw = np.floor(((pts[:, 3] % (2 * np.pi)) / (2 * np.pi)) * self.yaw_bins + 0.5).astype(np.int64) % self.yaw_bins
        return np.unique((row * self.seen.shape[1] + col) * self.yaw_bins + yaw)

    def value(self, states: np.ndarray) -> float:
        return float(self.seen.ravel()[np.asarray(states, np.int64) // self.yaw_bins].sum())


def headings(path: np.ndarray) -> np.ndarray:
    """Heading (rad) of each sample of an (N, 3) path, from its neighbours."""
    d = np.gradient(path[:, :2], axis=0) if len(path) > 1 else np.zeros((1, 2))
    return np.arctan2(d[:, 1], d[:, 0])


def path_information(path: np.ndarray, field: InfoField) -> float:
    """Score of a path (N, 3): the information of the unique states it visits."""
    return field.value(field.states(np.column_stack([path, headings(path)])))


@dataclass
class _Node:
    pose: np.ndarray  # x, y, heading
    parent: int
    samples: np.ndarray  # (K, 4) of the edge from the parent
    states: np.ndarray  # unique states from the root
    score: float
    length: float


def _edge_ok(samples: np.ndarray, env: Environment, config: PlanConfig, region) -> bool:
    if not contains_xy(region, samples[:, 0], samples[:, 1]).all():
        return False
    return bool((env.clearance(samples[:, :3]) >= config.vehicle.safety_distance).all())


def plan_photo(env: Environment, info: Grid, *, bbox_min: np.ndarray, bbox_max: np.ndarray, config: PlanConfig,
               object_id: str, frame: str) -> tuple[Mission, dict]:
    """The RRT photo passes over an object's footprint (bbox in the world frame), and the comparison with a
    lawnmower of the camera's footprint over the same area."""
    pc, v = config.photo, config.vehicle
    rng = np.random.default_rng(pc.seed)
    z = float(bbox_max[2]) + pc.altitude
    halfwidth = pc.altitude * np.tan(np.deg2rad(config.sensors.camera_hfov_deg / 2))
    field = InfoField.build(info, halfwidth, pc.yaw_bins)
    x0, y0 = float(bbox_min[0]) - pc.margin, float(bbox_min[1]) - pc.margin
    x1, y1 = float(bbox_max[0]) + pc.margin, float(bbox_max[1]) + pc.margin
    area = box(x0, y0, x1, y1)
    region = area.buffer(v.turn_radius * 2 + 1.0)  # room to turn around outside the photographed area
    # samples come from the high-information cells of the area (goal bias) or uniformly
    g = info
    rows, cols = np.nonzero(np.isfinite(g.values))
    cx, cy = g.cell_centers(rows, cols)
    inside = (cx >= x0) & (cx <= x1) & (cy >= y0) & (cy <= y1)
    weights = np.clip(np.nan_to_num(field.seen[rows[inside], cols[inside]]), 0.0, None)  # filters leave tiny negatives
    hot = np.column_stack([cx[inside], cy[inside]])
    p = weights / weights.sum() if weights.sum() > 0 else None
    root_pose = np.array([x0, y0, 0.0])
    root_states = field.states(np.array([[x0, y0, z, 0.0]]))
    nodes = [_Node(root_pose, -1, np.array([[x0, y0, z, 0.0]]), root_states, field.value(root_states), 0.0)]
    spacing = config.sample_spacing

    def grow(frm: int, target: np.ndarray, limit: float | None) -> _Node | None:
        a = nodes[frm]
        path = shortest(tuple(a.pose), tuple(target), v.turn_radius)
        s = sample_3d(path, z, z, spacing)
        if limit is not None and path.length > limit:
            cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(s[:, :2], axis=0).T))])
            s = s[cum <= limit]
        if len(s) < 2 or not _edge_ok(s, env, config, region):
            return None
        length = float(np.hypot(*np.diff(s[:, :2], axis=0).T).sum())
        states = np.union1d(a.states, field.states(s))
        return _Node(np.array([s[-1, 0], s[-1, 1], s[-1, 3]]), frm, s, states, field.value(states), a.length + length)

    for _ in range(pc.iterations):
        if p is not None and rng.random() < pc.goal_bias:
            xy = hot[rng.choice(len(hot), p=p)]
        else:
            xy = rng.uniform([x0, y0], [x1, y1])
        poses = np.array([n.pose for n in nodes])
        near = int(np.argmin(np.hypot(poses[:, 0] - xy[0], poses[:, 1] - xy[1])))
        heading = float(np.arctan2(xy[1] - poses[near, 1], xy[0] - poses[near, 0]))
        node = grow(near, np.array([xy[0], xy[1], heading]), pc.step)
        if node is None or node.length > pc.length_budget:
            continue
        parent = nodes[node.parent]
        if parent.parent >= 0:  # prune parent → grandparent when the direct edge gathers more per metre
            direct = grow(parent.parent, node.pose, None)
            if direct is not None and direct.length <= pc.length_budget and \
                    direct.score / max(direct.length, 1e-9) > node.score / max(node.length, 1e-9):
                node = direct
        nodes.append(node)
    best = max(range(len(nodes)), key=lambda k: (nodes[k].score, -nodes[k].length))
    chain = []
    k = best
    while k > 0:
        chain.append(nodes[k].samples)
        k = nodes[k].parent
    samples = np.concatenate([c if i == 0 else c[1:] for i, c in enumerate(chain[::-1])]) if chain else nodes[0].samples
    rrt_path = samples[:, :3]
    mission = Mission("photo", frame, [MissionElement(Motion.PHOTO_PASS, rrt_path, Action.SURVEY_PHOTOGRAPHY,
                                                      object=object_id)], v.speed)
    mower = plan_survey(area, config=config, z=z, start=np.array([x0, y0]), finish=np.array([x1, y1]),
                        width=2 * halfwidth, action=Action.SURVEY_PHOTOGRAPHY)
    mower_path = mower.path()
    info_rrt = path_information(rrt_path, field)
    info_mower = path_information(mower_path, field)
    stats = {
        "nodes": len(nodes), "altitude_m": pc.altitude, "depth_m": round(-z, 3), "length_m": round(mission.length, 2),
        "information": round(info_rrt, 4), "information_per_m": round(info_rrt / max(mission.length, 1e-9), 5),
        "lawnmower": {"length_m": round(mower.length, 2), "information": round(info_mower, 4),
                      "information_per_m": round(info_mower / max(mower.length, 1e-9), 5)},
    }
    stats["information_per_m_ratio_vs_lawnmower"] = round(stats["information_per_m"] / max(stats["lawnmower"]["information_per_m"], 1e-12), 3)
    return mission, stats
