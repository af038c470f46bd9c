"""The next-best-view loop of `plan scan` closed through the simulator's scanner: every view chosen is really
scanned in the true scene and integrated into the map (for the tests and benchmarks/bench_nbv.py)."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from auvpost.mapping.voxels import VoxelMap
from auvpost.planning.config import PlanConfig
from auvpost.planning.scan import NextBestView, View, scan_setup, scanner_directions
from auvpost.sim.scanner import RangeScanner, object_surface_samples
from auvpost.sim.scene import Scene


class SimulatedScanner:
    """observe(view): scan the true scene from the view, integrate into the map, refresh the NBV grid."""

    def __init__(self, scene: Scene, vm: VoxelMap, nbv: NextBestView, config: PlanConfig) -> None:
        self.scanner, self.vm, self.nbv, self.config = RangeScanner(scene), vm, nbv, config

    def __call__(self, view: View) -> None:
        dirs = scanner_directions(view.yaw, view.pitch, self.config)
        ends, got = self.scanner.scan(view.position, dirs, self.config.sensors.scanner_range)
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
