"""Sweep registration against known navigation errors: sweeps of a block on the seabed, each seen from its own
side and displaced as a wandering navigation would displace it, are put back together."""

from __future__ import annotations

import numpy as np
import open3d as o3d
from scipy.spatial.transform import Rotation

from auvpost.surface.registration import register_scans


def _sweeps(rng: np.random.Generator, offsets: np.ndarray) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """(true points, displaced points) of one sweep per offset, from views around two blocks on the seabed (one
    turned by 40°, so that every view sees faces of three directions: its whole displacement is observable)."""
    a = o3d.geometry.TriangleMesh.create_box(5.0, 3.0, 3.0).translate((-7.0, -1.5, 0.0))
    b = o3d.geometry.TriangleMesh.create_box(4.0, 4.0, 2.0).translate((-2.0, -2.0, 0.0))
    b.rotate(Rotation.from_euler("z", 40, degrees=True).as_matrix(), center=(0.0, 0.0, 0.0)).translate((3.0, 0.0, 0.0))
    ground = o3d.geometry.TriangleMesh.create_box(24.0, 24.0, 0.01).translate((-12.0, -12.0, -0.01))
    o3d.utility.random.seed(0)  # the same samples every run
    pcd = (a + b + ground).sample_points_uniformly(300_000, use_triangle_normal=True)
    pts, normals = np.asarray(pcd.points), np.asarray(pcd.normals)
    true, displaced = [], []
    for k, offset in enumerate(offsets):
        angle = 2 * np.pi * k / len(offsets)
        eye = np.array([11 * np.cos(angle), 11 * np.sin(angle), 7.0])
        facing = np.sum(normals * (eye - pts), axis=1) > 0
        sel = pts[facing & (np.linalg.norm(pts - eye, axis=1) < 15.0) & (rng.random(len(pts)) < 0.5)]
        turn = Rotation.from_rotvec(rng.normal(0, np.deg2rad(0.02), 3)).as_matrix()
        true.append(sel)
        displaced.append(sel @ turn.T + offset + rng.normal(0, 0.005, sel.shape))
    return true, displaced


def test_sweeps_displaced_by_the_navigation_are_put_back_together():
    rng = np.random.default_rng(4)
    # a wandering navigation: its error changes by a few centimetres from one view to the next
    offsets = np.cumsum(np.column_stack([rng.normal(0, 0.04, (8, 2)), rng.normal(0, 0.005, 8)]), axis=0)
    true, displaced = _sweeps(rng, offsets)
    reg = register_scans(displaced, 0.05)
    assert reg.pairs >= 8
    # what is left of each sweep's error after its correction, about the common offset (the frame stays the
    # navigation's): the prior between consecutive sweeps holds some of it back, but most is gone
    left = np.array([np.mean(d @ c[:3, :3].T + c[:3, 3] - t, axis=0) for d, c, t in zip(displaced, reg.corrections, true)])
    before = np.linalg.norm(offsets - offsets.mean(axis=0), axis=1)
    after = np.linalg.norm(left - left.mean(axis=0), axis=1)
    assert before.max() > 0.15 and after.max() < before.max() / 3, (before, after)
    assert np.linalg.norm(left.mean(axis=0) - offsets.mean(axis=0)) < 0.1
    assert reg.residual_m < 0.02
