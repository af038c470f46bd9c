"""`auvpost map`: rebuild the occupancy, elevation and information maps of a dive and detect its objects."""

from __future__ import annotations

import resource
import time
from collections import deque
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path

import numpy as np

from auvpost.config import Config, as_dict
from auvpost.io.dive import DiveInput, open_log
from auvpost.io.exports import hillshade, write_geotiff, write_octomap_bt, write_ply_points, write_png_preview
from auvpost.io.objects import load_objects
from auvpost.io.workspace import StepResult, Workspace, write_json
from auvpost.mapping.errors import MappingError
from auvpost.mapping.rays import RayStats, dive_rays, log_poses, sonar_pings
from auvpost.mapping.store import save_map
from auvpost.mapping.terrain import (COVERAGE_INTERPOLATED, COVERAGE_SOUNDED, SoundingGrid, detect_objects,
                                     gridded_elevation, information_map, match_detections)
from auvpost.mapping.voxels import SensorModel, VoxelMap, logodds
from auvpost.progress import progress

STEP = "map"
PINGS_PER_BATCH = 32
RAYS_IN_FLIGHT = 1 << 20  # rays read ahead of the integration: about 50 MB, whatever the dive's length
MAX_VOXELS_PER_RAY = 5000  # beyond, the map's memory would follow the water column, not the seabed
TYPICAL_BEAM_WIDTH_DEG = 1.0  # an MBES beam: its footprint at the returns' range is the finest useful voxel


def _check_ray_lengths(rays, resolution: float) -> None:
    """A clear stop, before memory runs out, when the returns are far too deep for the voxel edge."""
    lengths = np.linalg.norm(rays.ends - rays.origins, axis=1)
    typical = float(np.median(lengths))
    if typical / resolution > MAX_VOXELS_PER_RAY:
        footprint = typical * np.tan(np.deg2rad(TYPICAL_BEAM_WIDTH_DEG))
        raise MappingError(f"the sonar's returns are about {typical:.0f} m away: at {resolution:g} m voxels each beam "
                           f"would cross {typical / resolution:.0f} of them",
                           hint=f"give --resolution {max(footprint, typical / MAX_VOXELS_PER_RAY):.2g} or coarser "
                                f"(a {TYPICAL_BEAM_WIDTH_DEG:g}° beam's footprint there)")


class Integrator:
    """Integrates ray batches into a map, in order, on one worker thread while the caller reads the next ones (the
    map's kernel runs without the GIL). Up to RAYS_IN_FLIGHT rays may wait: enough read-ahead that the worker never
    idles on a slow message, and a bound, so that memory does not follow the dive's length. Leaving the context
    waits for the last batch; the worker first loads the kernel from numba's cache."""

    def __init__(self, vm: VoxelMap) -> None:
        self.vm = vm
        self.finished = time.perf_counter()  # when the last batch so far was integrated (perf_counter)
        self._worker = ThreadPoolExecutor(1)
        self._pending: deque[tuple[Future, int]] = deque([(self._worker.submit(vm.load_kernels), 0)])
        self._waiting = 0  # rays submitted and not yet integrated

    def add(self, rays) -> None:
        self._pending.append((self._worker.submit(self._integrate, rays), len(rays.hits)))
        self._waiting += len(rays.hits)
        while self._pending and (self._waiting > RAYS_IN_FLIGHT or self._pending[0][0].done()):
            self._pop()

    def _integrate(self, rays) -> None:
        self.vm.integrate(rays.origins, rays.ends, rays.hits, rays.scan_starts)
        self.finished = time.perf_counter()

    def _pop(self) -> None:
        future, n = self._pending.popleft()
        self._waiting -= n
        future.result()  # an integration error raises here

    def __enter__(self) -> Integrator:
        return self

    def __exit__(self, *exc) -> None:
        try:
            while self._pending and exc[0] is None:
                self._pop()
        finally:
            self._worker.shutdown(wait=True, cancel_futures=True)


def read_sonar(log, config: Config, integrator: Integrator) -> tuple[SoundingGrid, RayStats, float, str]:
    """Read every sonar ping of the log into rays for the integrator and soundings for the elevation grid; returns
    (soundings, ray statistics, navigation σ (m), world frame)."""
    mc = config.map
    soundings = SoundingGrid(mc.resolution)
    stats = RayStats()
    checked = False
    poses, frame = log_poses(log, mc)
    track = poses.track
    with progress("mapping pings", total=sonar_pings(log)) as advance:
        for pings, rays in dive_rays(log, mc, stats, poses, batch_size=PINGS_PER_BATCH):
            if len(rays.hits):
                if not checked:
                    _check_ray_lengths(rays, mc.resolution)
                    checked = True
                integrator.add(rays)
                soundings.add(rays)
            advance(pings)
    if stats.hits == 0:
        raise MappingError(f"no usable sonar returns in {log.path} ({stats.beams} beams, {stats.invalid} invalid, "
                           f"{stats.no_navigation} without navigation)", hint="check the sonar topic, max_range and navigation")
    sigma = mc.nav_sigma
    if sigma is None:
        sigma = track.position_sigma() if track is not None else float("nan")
        if not np.isfinite(sigma):
            sigma = mc.nav_sigma_default
    return soundings, stats, float(sigma), frame


def run(dive: DiveInput, workspace: Workspace, config: Config, *, force: bool = False) -> StepResult:
    """Build the map step of a dive into workspace/map/ (skipped when inputs and config are unchanged)."""
    inputs = {"log": dive.log}
    if dive.objects is not None:
        inputs["objects"] = dive.objects
    objects = load_objects(dive.objects) if dive.objects is not None else []
    cfg = {"ingest": as_dict(config.ingest), "map": as_dict(config.map)}

    def build(out: Path) -> None:
        t0 = time.perf_counter()
        mc = config.map
        vm = VoxelMap(mc.resolution, SensorModel.from_probabilities(mc.p_hit, mc.p_miss, mc.clamp_min, mc.clamp_max))
        # the files are written beside the grids' computation (their encoders run without the GIL)
        with ThreadPoolExecutor(2) as writer:
            with open_log(dive.log, config.ingest) as log, Integrator(vm) as integrator:
                soundings, stats, sigma, frame = read_sonar(log, config, integrator)
                georef = log.georef
                # the terrain products need the soundings alone: made while the last rays are integrated
                spacing = soundings.spacing()
                radius = mc.fill_radius if mc.fill_radius is not None else max(spacing, vm.resolution * np.sqrt(2))
                elevation, coverage = gridded_elevation(soundings, radius)
                info = information_map(elevation, sigma)
                detections = detect_objects(elevation, info, mc)
                match_detections(detections, objects)
                geo = dict(x0=elevation.x0, y0=elevation.y0, resolution=elevation.resolution, frame=frame)
                if georef is not None:
                    geo.update(crs=georef.crs, origin=tuple(georef.origin))
                files = [writer.submit(write_geotiff, out / f"{name}.tif", grid, description=description, **geo)
                         for name, grid, description in (
                             ("elevation", elevation.values, "elevation (m, ENU z)"),
                             ("coverage", coverage, "0 no sounding, 1 sounded, 2 interpolated"),
                             ("information", info.values, "information I = B * G"))]
                boxes = [d.pixel_box for d in detections]
                names = [d.matched_object or d.id for d in detections]
                write_png_preview(out / "elevation.png", elevation.values, boxes=boxes, labels=names,
                                  shade=hillshade(elevation.values, elevation.resolution))
                write_png_preview(out / "information.png", info.values, boxes=boxes, labels=names)
                dets = [d.as_dict() for d in detections]
                if georef is not None:  # each detection also in the projected CRS and in WGS 84
                    for d in dets:
                        e, n = georef.origin[0] + d["centroid"][0], georef.origin[1] + d["centroid"][1]
                        lon, lat = georef.to_geographic(e, n)
                        d["centroid_projected"] = [round(float(e), 3), round(float(n), 3)]
                        d["centroid_lonlat"] = [round(float(lon), 8), round(float(lat), 8)]
                write_json(out / "detections.json", {"frame": frame, "detections": dets})
            t_integrate = integrator.finished - t0
            threshold = logodds(mc.occupied_threshold)
            files += [writer.submit(save_map, out / "voxels.npz", vm, frame=frame),
                      writer.submit(lambda: write_octomap_bt(out / "map.bt", vm.octree_leaves(threshold), vm.resolution))]
            occupied_ijk, occupied_lo = vm.occupied_voxels(threshold)
            write_ply_points(out / "occupied.ply", vm.centers(occupied_ijk), {"probability": 1.0 / (1.0 + np.exp(-occupied_lo))})
            for f in files:  # a failed write raises here
                f.result()
        seconds = time.perf_counter() - t0
        write_json(out / "summary.json", {
            "frame": frame, "georef": georef.as_dict() if georef is not None else None,
            "resolution": vm.resolution, "rays_integrated": int(vm.rays), "pings": stats.pings,
            "beams": stats.beams, "beams_hit": stats.hits, "beams_cleared": stats.cleared,
            "beams_invalid": stats.invalid, "beams_beyond_max_range": stats.beyond_max_range,
            "beams_without_navigation": stats.no_navigation, "voxels_occupied": len(occupied_ijk),
            "voxels_free": vm.known_count - len(occupied_ijk), "blocks": vm.block_count, "map_memory_mb": round(vm.nbytes / 2**20, 1),
            "nav_sigma_m": round(sigma, 4), "seconds": round(seconds, 3), "seconds_integration": round(t_integrate, 3),
            "rays_per_second": round(vm.rays / max(t_integrate, 1e-9), 1),
            "peak_memory_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),
            "elevation_grid": {"x0": elevation.x0, "y0": elevation.y0, "resolution": elevation.resolution,
                               "shape": list(elevation.values.shape), "fill_radius_m": round(radius, 3),
                               "sounding_spacing_m": round(spacing, 3),
                               "cells_sounded": int((coverage == COVERAGE_SOUNDED).sum()),
                               "cells_interpolated": int((coverage == COVERAGE_INTERPOLATED).sum())},
            "detections": dets,
        })

    return workspace.run_step(STEP, inputs=inputs, config=cfg, build=build, force=force)
