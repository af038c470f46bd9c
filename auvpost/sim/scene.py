"""Procedural scenes: a seabed height field and subsea structures, with their characteristic points (CPs)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import open3d as o3d

from auvpost.geometry import matrix_to_quat
from auvpost.sim.config import SceneKind, SimConfig
from auvpost.sim.errors import SimulationError
from auvpost.sim.texture import fbm

SAND, STEEL, YELLOW, RUST, PANEL, CONCRETE, HAZARD = 0, 1, 2, 3, 4, 5, 7
SEABED_DEPTH = -40.0  # m, ENU z of the mean seabed


def box(size: tuple[float, float, float], lo: tuple[float, float, float]) -> o3d.geometry.TriangleMesh:
    """Closed box of the given size whose minimum corner is lo."""
    mesh = o3d.geometry.TriangleMesh.create_box(*size)
    mesh.translate(np.asarray(lo, float))
    return mesh


def cylinder(radius: float, length: float, center: tuple[float, float, float], axis: str) -> o3d.geometry.TriangleMesh:
    mesh = o3d.geometry.TriangleMesh.create_cylinder(radius=radius, height=length, resolution=24)
    rot = {"z": np.eye(3), "x": np.array([[0, 0, 1], [0, 1, 0], [-1, 0, 0.0]]), "y": np.array([[1, 0, 0], [0, 0, 1], [0, -1, 0.0]])}[axis]
    mesh.rotate(rot, center=(0, 0, 0))
    mesh.translate(np.asarray(center, float))
    return mesh


def box_top_corners(size: tuple[float, float, float], lo: tuple[float, float, float]) -> list[list[float]]:
    x0, y0, z0 = lo
    sx, sy, sz = size
    return [[x0, y0, z0 + sz], [x0 + sx, y0, z0 + sz], [x0 + sx, y0 + sy, z0 + sz], [x0, y0 + sy, z0 + sz]]


@dataclass
class SceneObject:
    """A structure: parts in its own frame (origin on the seabed, z up), placed by position and yaw."""

    id: str
    kind: str
    position: np.ndarray
    yaw: float
    parts: list[tuple[o3d.geometry.TriangleMesh, int]]
    cp_sets: dict[str, dict[int, list[float]]]
    targets: list[dict] = field(default_factory=list)

    def rotation_matrix(self) -> np.ndarray:
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])

    def orientation(self) -> np.ndarray:
        return matrix_to_quat(self.rotation_matrix())

    def to_world(self, pts: np.ndarray) -> np.ndarray:
        return np.asarray(pts, float) @ self.rotation_matrix().T + self.position

    def world_parts(self) -> list[tuple[o3d.geometry.TriangleMesh, int]]:
        out = []
        for mesh, material in self.parts:
            m = o3d.geometry.TriangleMesh(mesh)
            m.rotate(self.rotation_matrix(), center=(0, 0, 0))
            m.translate(self.position)
            out.append((m, material))
        return out

    def world_mesh(self) -> o3d.geometry.TriangleMesh:
        merged = o3d.geometry.TriangleMesh()
        for m, _ in self.world_parts():
            merged += m
        return merged

    def height(self) -> float:
        return float(np.asarray(self.world_mesh().vertices)[:, 2].max() - self.position[2])


class FlatFloor:
    """A level floor at a depth (a test tank's)."""

    def __init__(self, depth: float) -> None:
        self.depth = depth

    def height(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        return np.full(np.broadcast(np.asarray(x), np.asarray(y)).shape, self.depth)

    def mesh(self, extent: tuple[float, float, float, float]) -> o3d.geometry.TriangleMesh:
        x0, x1, y0, y1 = extent
        return box((x1 - x0, y1 - y0, 0.2), (x0, y0, self.depth - 0.2))


class Seabed:
    """A gentle height field z(x, y): two long swells, a slope and multi-octave roughness."""

    def __init__(self, seed: int) -> None:
        rng = np.random.default_rng(seed)
        self.seed = seed
        self.phases = rng.uniform(0, 2 * np.pi, 4)
        self.slope = rng.normal(0, 0.01, 2)

    def height(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        x, y = np.asarray(x, float), np.asarray(y, float)
        swell = 0.35 * np.sin(x / 9.0 + self.phases[0]) * np.cos(y / 11.0 + self.phases[1])
        swell += 0.2 * np.sin((x + y) / 6.0 + self.phases[2])
        pts = np.stack([np.ravel(x), np.ravel(y), np.zeros(np.size(x))], axis=1)
        rough = (fbm(pts, seed=self.seed + 3, scale=4.0, octaves=3).reshape(np.shape(x)) - 0.5) * 0.3
        return SEABED_DEPTH + self.slope[0] * x + self.slope[1] * y + swell + rough

    def mesh(self, extent: tuple[float, float, float, float], spacing: float = 0.5) -> o3d.geometry.TriangleMesh:
        x0, x1, y0, y1 = extent
        xs = np.arange(x0, x1 + spacing / 2, spacing)
        ys = np.arange(y0, y1 + spacing / 2, spacing)
        gx, gy = np.meshgrid(xs, ys)
        verts = np.stack([gx.ravel(), gy.ravel(), self.height(gx, gy).ravel()], axis=1)
        nx = len(xs)
        i, j = np.meshgrid(np.arange(len(ys) - 1), np.arange(nx - 1), indexing="ij")
        a = (i * nx + j).ravel()
        tris = np.concatenate([np.stack([a, a + 1, a + nx + 1], 1), np.stack([a, a + nx + 1, a + nx], 1)])
        mesh = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(verts), o3d.utility.Vector3iVector(tris))
        mesh.compute_vertex_normals()
        return mesh


def _manifold(oid: str, position: np.ndarray, yaw: float) -> SceneObject:
    parts: list[tuple[o3d.geometry.TriangleMesh, int]] = []
    parts.append((box((6.0, 4.0, 0.3), (-3.0, -2.0, 0.0)), STEEL))  # skid
    for sx in (-1, 1):
        for sy in (-1, 1):
            parts.append((box((0.3, 0.3, 2.0), (sx * 2.85 - 0.15, sy * 1.85 - 0.15, 0.3)), HAZARD))  # posts, striped
    for sy in (-1, 1):
        parts.append((box((6.0, 0.3, 0.3), (-3.0, sy * 1.85 - 0.15, 2.3)), YELLOW))  # top beams along x
    for sx in (-1, 1):
        parts.append((box((0.3, 3.4, 0.3), (sx * 2.85 - 0.15, -1.7, 2.3)), YELLOW))  # top beams along y
    parts.append((cylinder(0.2, 5.0, (0.0, 0.0, 1.0), "x"), STEEL))  # header pipe
    for x in (-1.5, 0.0, 1.5):
        parts.append((cylinder(0.12, 0.7, (x, 0.0, 0.65), "z"), STEEL))  # branches into the skid
    valve_lo = [(-1.25, -0.25, 0.75), (0.75, -0.25, 0.75)]
    for lo in valve_lo:
        parts.append((box((0.5, 0.5, 0.5), lo), RUST))
        parts.append((cylinder(0.25, 0.06, (lo[0] + 0.25, lo[1] + 0.25, 1.28), "z"), HAZARD))  # hand wheel
    module = ((1.2, 0.8, 0.9), (-2.4, 0.6, 0.3))
    parts.append((box(*module), PANEL))  # control module
    tree = ((0.8, 0.8, 0.6), (1.4, -1.4, 0.3))
    parts.append((box(*tree), YELLOW))  # the tree, painted
    parts.append((box((1.0, 0.1, 0.7), (1.5, 1.3, 0.3)), PANEL))  # control panel plate
    frame_outer = [[-3.0, -2.0, 2.6], [3.0, -2.0, 2.6], [3.0, 2.0, 2.6], [-3.0, 2.0, 2.6]]
    frame_inner = [[-2.7, -1.7, 2.6], [2.7, -1.7, 2.6], [2.7, 1.7, 2.6], [-2.7, 1.7, 2.6]]
    set_a = frame_outer + frame_inner + box_top_corners(*module)
    set_b = box_top_corners(*tree) + box_top_corners((0.5, 0.5, 0.5), valve_lo[1]) + frame_outer[1:3]
    cp_sets = {
        "A": {i + 1: p for i, p in enumerate(set_a)},
        "B": {i + 1: p for i, p in enumerate(set_b)},
    }
    targets = [
        {"id": "valve_1", "position": [-1.0, 0.0, 1.31], "cp_set": "A"},
        {"id": "control_panel", "position": [2.0, 1.3, 0.65], "cp_set": "B"},
        {"id": "valve_2", "position": [1.0, 0.0, 1.31], "cp_set": "B"},
    ]
    return SceneObject(oid, "manifold", position, yaw, parts, cp_sets, targets)


def _flat(oid: str, position: np.ndarray, yaw: float) -> SceneObject:
    slab = ((4.0, 2.5, 0.4), (-2.0, -1.25, 0.0))
    lid = ((0.8, 0.6, 0.3), (0.6, -0.2, 0.4))
    parts = [(box(*slab), CONCRETE), (box(*lid), YELLOW), (cylinder(0.15, 3.0, (-0.4, -0.8, 0.55), "x"), STEEL)]
    cps = box_top_corners(*slab) + box_top_corners(*lid)
    return SceneObject(oid, "flat", position, yaw, parts, {"A": {i + 1: p for i, p in enumerate(cps)}},
                       [{"id": "lid", "position": [1.0, 0.1, 0.7], "cp_set": "A"}])


def _pile(oid: str, position: np.ndarray, yaw: float) -> SceneObject:
    return SceneObject(oid, "pile", position, yaw, [(cylinder(0.25, 3.0, (0.0, 0.0, 1.5), "z"), STEEL)], {}, [])


def _frame(oid: str, position: np.ndarray, yaw: float) -> SceneObject:
    return SceneObject(oid, "frame", position, yaw, [(box((1.0, 0.6, 2.8), (-0.5, -0.3, 0.0)), YELLOW)], {}, [])


def _spool(oid: str, position: np.ndarray, yaw: float) -> SceneObject:
    return SceneObject(oid, "spool", position, yaw, [(cylinder(0.2, 2.0, (0.0, 0.0, 0.2), "x"), STEEL)], {}, [])


def _block(oid: str, position: np.ndarray, yaw: float) -> SceneObject:
    size, lo = (12.0, 12.0, 8.0), (-6.0, -6.0, 0.0)
    cps = box_top_corners(size, lo)
    return SceneObject(oid, "breakwater_block", position, yaw, [(box(size, lo), CONCRETE)],
                       {"A": {i + 1: p for i, p in enumerate(cps)}}, [])


@dataclass
class Scene:
    kind: SceneKind
    seed: int
    extent: tuple[float, float, float, float]  # x0, x1, y0, y1 of the survey area, m
    seabed: Seabed | FlatFloor
    objects: list[SceneObject]
    extra: list[tuple[o3d.geometry.TriangleMesh, int]] = field(default_factory=list)
    margin: float = 30.0  # m of seabed around the survey area

    def seabed_mesh(self) -> o3d.geometry.TriangleMesh:
        x0, x1, y0, y1 = self.extent
        m = self.margin
        return self.seabed.mesh((x0 - m, x1 + m, y0 - m, y1 + m))

    def parts(self) -> list[tuple[o3d.geometry.TriangleMesh, int]]:
        """Every mesh of the scene with its material, seabed first."""
        out = [(self.seabed_mesh(), SAND)]
        for obj in self.objects:
            out += obj.world_parts()
        return out + self.extra

    def mesh(self) -> o3d.geometry.TriangleMesh:
        merged = o3d.geometry.TriangleMesh()
        for m, _ in self.parts():
            merged += m
        return merged

    def top_height(self, x: float, y: float, radius: float) -> float:
        """Highest scene point within radius of (x, y): the ground the vehicle must clear."""
        ground = float(np.max(self.seabed.height(np.array([x, x + radius, x - radius, x, x]),
                                                 np.array([y, y, y, y + radius, y - radius]))))
        for obj in self.objects:
            v = np.asarray(obj.world_mesh().vertices)
            near = np.hypot(v[:, 0] - x, v[:, 1] - y) < radius + 1.0
            if np.any(near):
                ground = max(ground, float(v[near, 2].max()))
        return ground


def _place(seabed: Seabed, oid: str, builder, xy: tuple[float, float], yaw_deg: float, footprint: float) -> SceneObject:
    x, y = xy
    ring = np.linspace(0, 2 * np.pi, 12, endpoint=False)
    # the structure has settled 5 cm into the mean seabed under its footprint: buried on the high side,
    # standing proud on the low side, as real ones do
    r = np.concatenate([np.zeros(1), np.full(12, footprint / 2), np.full(12, footprint)])
    a = np.concatenate([np.zeros(1), ring, ring])
    ground = float(seabed.height(x + r * np.cos(a), y + r * np.sin(a)).mean())
    return builder(oid, np.array([x, y, ground - 0.05]), np.deg2rad(yaw_deg))


def build_scene(config: SimConfig) -> Scene:
    """The scene of the config, deterministic in the seed."""
    rng = np.random.default_rng(config.seed + 1000)
    seabed = Seabed(config.seed)
    jitter = lambda s: tuple(rng.uniform(-s, s, 2))  # noqa: E731
    if config.scene is SceneKind.MANIFOLD:
        extent = (-18.0, 18.0, -18.0, 18.0)
        dx, dy = jitter(2.0)
        objects = [_place(seabed, "manifold_1", _manifold, (dx, dy), rng.uniform(-30, 30), 3.5)]
    elif config.scene is SceneKind.FLAT:
        extent = (-15.0, 15.0, -15.0, 15.0)
        dx, dy = jitter(2.0)
        objects = [_place(seabed, "slab_1", _flat, (dx, dy), rng.uniform(-30, 30), 2.4)]
    elif config.scene is SceneKind.BREAKWATER:
        extent = (-35.0, 35.0, -25.0, 25.0)
        objects = [
            _place(seabed, f"block_{i + 1}", _block, (x + rng.uniform(-1, 1), y + rng.uniform(-1, 1)), rng.uniform(-10, 10), 8.5)
            for i, (x, y) in enumerate([(-20.0, -4.0), (0.0, 5.0), (20.0, -3.0)])
        ]
    elif config.scene is SceneKind.TANK:
        return _tank(rng, config.seed)
    else:  # pragma: no cover
        raise SimulationError(f"unknown scene {config.scene}")
    scene = Scene(config.scene, config.seed, extent, seabed, objects)
    if config.extra_mesh:
        scene.extra.append((_load_extra(config.extra_mesh, scene), STEEL))
    return scene


TANK_HALF = (5.0, 4.0)  # m: the tank's inner half length and width; its water 4 m deep, the surface at z = 0
TANK_DEPTH = 4.0


def _tank(rng: np.random.Generator, seed: int) -> Scene:
    """A test tank: concrete floor and walls, a pile and a frame standing through the scanning plane at mid-depth,
    a spool lying on the floor; their places and headings vary with the seed."""
    hx, hy = TANK_HALF
    floor = FlatFloor(-TANK_DEPTH)
    walls = [box((0.2, 2 * hy + 0.4, TANK_DEPTH + 0.5), (sx * hx + (sx - 1) * 0.1, -hy - 0.2, -TANK_DEPTH - 0.2))
             for sx in (-1, 1)]
    walls += [box((2 * hx, 0.2, TANK_DEPTH + 0.5), (-hx, sy * hy + (sy - 1) * 0.1, -TANK_DEPTH - 0.2)) for sy in (-1, 1)]
    jitter = lambda: rng.uniform(-0.4, 0.4, 2)  # noqa: E731
    objects = [
        builder(oid, np.array([*(np.array(xy) + jitter()), -TANK_DEPTH]), np.deg2rad(rng.uniform(-40, 40)))
        for oid, builder, xy in (("pile_1", _pile, (2.6, 1.8)), ("frame_1", _frame, (-2.4, -1.6)),
                                 ("spool_1", _spool, (1.5, -2.4)))
    ]
    return Scene(SceneKind.TANK, seed, (-hx, hx, -hy, hy), floor, objects, [(w, CONCRETE) for w in walls], margin=0.0)


def _load_extra(path: str, scene: Scene) -> o3d.geometry.TriangleMesh:
    """An external mesh, set on the seabed in the free quarter of the area (x and y at 70 % of the extent)."""
    if not Path(path).exists():
        raise SimulationError(f"extra mesh {path} does not exist")
    mesh = o3d.io.read_triangle_mesh(str(path))
    if len(mesh.triangles) == 0:
        raise SimulationError(f"extra mesh {path} has no triangles", hint="give a PLY or OBJ triangle mesh")
    v = np.asarray(mesh.vertices)
    x0, x1, y0, y1 = scene.extent
    x, y = x0 + 0.15 * (x1 - x0), y0 + 0.15 * (y1 - y0)
    mesh.translate(np.array([x, y, float(scene.seabed.height(x, y))]) - np.array([*v[:, :2].mean(0), v[:, 2].min()]))
    mesh.compute_vertex_normals()
    return mesh
