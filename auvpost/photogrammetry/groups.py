"""Frames that SfM left in separate groups — no SfM point in common, as when a pass from another heading matched
no feature with the rest (murky water) — tied through their dense surfaces: each smaller group is moved onto the
others by point-to-plane ICP of its depth maps onto theirs, starting from where the navigation placed it. Feature
points of two passes are different samples of the surfaces; the dense depth is the surfaces themselves."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import open3d as o3d

from auvpost.geometry import apply_transform
from auvpost.meshes import placement_error
from auvpost.photogrammetry.config import ReconstructConfig
from auvpost.photogrammetry.dense import FrameDepths
from auvpost.photogrammetry.images import ImageSet
from auvpost.photogrammetry.sfm import SparseModel, frame_name

TIE_GATES = (0.2, 0.08, 0.04)  # m: ICP's correspondence distance, coarse to fine (the navigation's error between two
# passes is about 10 cm over 10 s on the simulated dives; the last gate is two TSDF voxels)
MIN_TIE_OVERLAP = 0.2  # share of a group's dense points within the last gate of the others' surface: with less,
# the group keeps the navigation's placement
AGREE = 0.02  # m: ICP started from the navigation's placement and from it shifted by half the first gate along each axis
# must end within this (RMS over the group's points) of one another: surfaces that fix every degree of freedom of the
# move have one minimum, a seabed alone lets each start slide to its own place (1.6 m on a 6 s seabed window of the
# sample from the navigation's start)
STRIDE = 4  # px: the depth maps are sampled every STRIDE-th pixel each way
THIN_EVERY = 16  # frames' points gathered before a group's points are thinned to one per TSDF voxel again


def frame_groups(sparse: SparseModel, names: list[str]) -> list[list[int]]:
    """The registered frames (indices into names) joined by the SfM points they share, largest group first."""
    index = {n: i for i, n in enumerate(names)}
    by_image = {im.image_id: index.get(frame_name(im.name)) for im in sparse.reconstruction.images.values()}
    parent = list(range(len(names)))

    def root(a: int) -> int:
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    for point in sparse.reconstruction.points3D.values():
        frames = {by_image[e.image_id] for e in point.track.elements} - {None}
        first = root(frames.pop()) if frames else None
        for f in frames:
            parent[root(f)] = first
    groups: dict[int, list[int]] = {}
    for i in range(len(names)):
        groups.setdefault(root(i), []).append(i)
    return sorted(groups.values(), key=lambda g: (-len(g), g[0]))


def _back_project(depth: np.ndarray, K: np.ndarray, world_from_view: np.ndarray) -> np.ndarray:
    v, u = np.mgrid[0:depth.shape[0]:STRIDE, 0:depth.shape[1]:STRIDE]
    z = depth[v, u]
    ok = z > 0
    rays = np.linalg.solve(K, np.stack([u[ok], v[ok], np.ones(ok.sum())]).astype(float))
    return (world_from_view[:3, :3] @ (rays * z[ok]) + world_from_view[:3, 3:4]).T


def _cloud(points: list[np.ndarray], voxel: float) -> o3d.geometry.PointCloud:
    """The points, one per voxel: a group's surface, whose size follows the area seen, not the frames."""
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.vstack(points) if points else np.zeros((0, 3))))
    return cloud.voxel_down_sample(voxel)


def _icp(source: o3d.geometry.PointCloud, target: o3d.geometry.PointCloud, start: np.ndarray):
    """Point-to-plane ICP through TIE_GATES from start: (transform, its fitness at the last gate)."""
    transform = start
    for gate in TIE_GATES:
        result = o3d.pipelines.registration.registration_icp(
            source, target, gate, transform, o3d.pipelines.registration.TransformationEstimationPointToPlane(),
            o3d.pipelines.registration.ICPConvergenceCriteria(max_iteration=30))
        transform = np.asarray(result.transformation)
    return transform, float(result.fitness)


def tie_groups(images: ImageSet, sparse: SparseModel, config: ReconstructConfig) -> tuple[SparseModel, dict]:
    """The model with every smaller group of frames moved onto the others where their dense surfaces overlap enough
    (MIN_TIE_OVERLAP), and what was done: the groups' sizes and, per smaller group, its overlap and move."""
    names = [n for n in images.names if n in sparse.world_from_left]
    groups = frame_groups(sparse, names)
    report: dict = {"groups": [len(g) for g in groups], "ties": []}
    if len(groups) < 2:
        return sparse, report
    depths = FrameDepths(images, sparse, replace(config, right_depth=False))  # the tie uses the left depth alone
    group_of = {i: g for g, members in enumerate(groups) for i in members}
    points: list[list[np.ndarray]] = [[] for _ in groups]

    def collect(i: int, views: list) -> None:
        if views:
            depth, _, world_from_view = views[0]
            group = points[group_of[i]]
            group.append(_back_project(depth, depths.K, world_from_view))
            if len(group) >= THIN_EVERY:
                group[:] = [np.asarray(_cloud(group, config.voxel).points)]

    depths.each(collect, "tying the SfM groups")
    normals = o3d.geometry.KDTreeSearchParamHybrid(radius=4 * config.voxel, max_nn=30)
    target = _cloud(points[0], config.voxel)
    target.estimate_normals(normals)
    for g in range(1, len(groups)):
        source = _cloud(points[g], config.voxel)
        if len(source.points) == 0 or len(target.points) == 0:
            report["ties"].append({"frames": len(groups[g]), "overlap": 0.0, "tied": False})
            continue
        transform, overlap = _icp(source, target, np.eye(4))
        p = np.asarray(source.points)
        tied_p = apply_transform(transform, p)
        spread = 0.0
        for shift in np.vstack([np.eye(3), -np.eye(3)]) * TIE_GATES[0] / 2:
            start = np.eye(4)
            start[:3, 3] = shift
            other = _icp(source, target, start)[0] @ np.linalg.inv(transform)  # from this tie to that start's
            spread = max(spread, placement_error(tied_p, other)["placement_error_m"])
        move = placement_error(p, transform)
        # one minimum, enough surface in common, and a move within the navigation's own σ
        tied = spread <= AGREE and overlap >= MIN_TIE_OVERLAP and move["placement_error_m"] <= config.prior_sigma
        report["ties"].append({"frames": len(groups[g]), "overlap": round(overlap, 3), "spread_m": spread,
                               "tied": bool(tied), "moved_m": move["placement_error_m"],
                               "turned_deg": move["placement_error_deg"]})
        if tied:
            sparse = sparse.frames_moved({names[i] for i in groups[g]}, transform)
            target += source.transform(transform)  # later groups tie to this one too
            target.estimate_normals(normals)
    return sparse, report
