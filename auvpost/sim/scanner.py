"""A simulated 3D scanner for the next-best-view loop of `plan scan`: rays cast through the true scene, integrated
into the NBV map; and the surface coverage of the true objects that the loop is measured by."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from auvpost.mapping.voxels import VoxelMap
from auvpost.planning.config import PlanConfig
from auvpost.planning.scan import NextBestView, View, scan_setup, scanner_directions
from auvpost.sim.scene import Scene
from auvpost.sim.sensors import RayScene


def object_surface_samples(scene: Scene, spacing: float = 0.25) -> np.ndarray:
    """Points on the objects' surfaces a scanner can see: not facing down, above the seabed by a voxel or more."""
    pts = []
    for obj in scene.objects:
        mesh = obj.world_mesh()
        mesh.compute_triangle_normals()
        area = mesh.get_surface_area()
        pcd = mesh.sample_points_uniformly(number_of_points=max(100, int(area / spacing ** 2)), use_triangle_normal=True)
        p, n = np.asarray(pcd.points), np.asarray(pcd.normals)
        keep = (n[:, 2] > -0.5) & (p[:, 2] > scene.seabed.height(p[:, 0], p[:, 1]) + 0.6)
        pts.append(p[keep])
    return np.concatenate(pts)


class SimulatedScanner:
    """observe(view): scan the true scene from the view, integrate into the map, refresh the NBV grid."""

    def __init__(self, scene: Scene, vm: VoxelMap, nbv: NextBestView, config: PlanConfig) -> None:
        self.rays, self.vm, self.nbv, self.config = RayScene(scene), vm, nbv, config

    def __call__(self, view: View) -> None:
        dirs = scanner_directions(view.yaw, view.pitch, self.config)
        hit = self.rays.cast(view.position[None], dirs)
        rng = self.config.sensors.scanner_range
        got = hit["hit"] & (hit["t"] <= rng)
        t = np.where(got, hit["t"], rng)
        ends = view.position + dirs * t[:, None]
        self.vm.integrate(np.broadcast_to(view.position, ends.shape), ends, got, np.array([0, len(ends)]))
        self.nbv.grid.refresh(self.vm)

    def coverage(self, samples: np.ndarray) -> float:
        """Share of the surface samples within one voxel of an occupied voxel of the map."""
        ijk, lo = self.vm.known_voxels()
        occ = self.vm.centers(ijk[lo > 0])
        if len(occ) == 0:
            return 0.0
        d, _ = cKDTree(occ).query(samples, k=1)
        return float((d <= self.vm.resolution).mean())


def simulate_scan(scene: Scene, vm: VoxelMap, regions: list[dict], config: PlanConfig) -> tuple[list, list, list]:
    """The NBV loop of `plan scan` run against the true scene from the map vm (at the scan resolution): every view
    is really scanned, so the loop stops on the true surface coverage. Returns (views, legs, per-view records)."""
    nbv, start = scan_setup(vm, regions, config)
    scanner = SimulatedScanner(scene, vm, nbv, config)
    samples = object_surface_samples(scene)
    return nbv.run(start, 0.0, scanner, lambda: scanner.coverage(samples))
