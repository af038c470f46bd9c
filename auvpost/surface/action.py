"""`auvpost model`: a 3D model of what the range sensor saw — the MBES (or any sonar the map reads) of a dive or a
survey file — with its accuracy against the truth where the dive has one."""

from __future__ import annotations

import shutil
import time
from pathlib import Path

import numpy as np
import open3d as o3d

from auvpost import meshes
from auvpost.config import Config, as_dict
from auvpost.io.dive import DiveInput, open_log
from auvpost.io.exports import write_coloured_mesh, write_ply_points
from auvpost.io.objects import object_box
from auvpost.io.records import Role
from auvpost.io.truth import true_objects_box
from auvpost.io.workspace import StepResult, Workspace, write_json
from auvpost.mapping.rays import sonar_pings
from auvpost.photogrammetry.errors import ReconstructionError
from auvpost.photogrammetry.images import from_dive
from auvpost.photogrammetry.texture import bake, export
from auvpost.progress import progress
from auvpost.surface.fusion import compare
from auvpost.surface.mesh import filtered, height_colours, surface
from auvpost.surface.points import Returns, collect
from auvpost.surface.visibility import seen_by_sensor

STEP = "model"
TRUTH_SPACING = 0.03  # m between the truth samples recall is measured on
ICP_SAMPLES = 30_000  # model samples registered onto the truth
TAUS = (0.05, 0.1)  # m: F-score thresholds, the range sensors' (a sonar's footprint is centimetres to decimetres)


def run(dive: DiveInput, ws: Workspace, config: Config, *, force: bool = False) -> StepResult:
    """Model the dive's range returns into WS/model/ (skipped when inputs and config are unchanged)."""
    mc = config.model
    inputs = {"log": dive.log}
    detections = ws.step_dir("map") / "detections.json"
    if mc.object and detections.exists():
        inputs["detections"] = detections
    if dive.objects is not None:
        inputs["objects"] = dive.objects
    if dive.truth is not None and (dive.truth / "scene.ply").exists():
        inputs["truth"] = dive.truth / "scene.ply"
    photo = ws.step_dir("reconstruct") / "model.ply"
    if photo.exists():  # the same dive's photogrammetric model: one sensor checks the other
        inputs["photogrammetry"] = photo

    def build(out: Path) -> None:
        t0 = time.perf_counter()
        box = None
        if mc.object:
            lo, hi = object_box(mc.object, objects=dive.objects, detections=detections)
            box = (lo - mc.region_margin, hi + mc.region_margin)
        spacing = mc.spacing or config.map.resolution / 2
        with open_log(dive.log, config.ingest) as log:
            with progress("placing the returns", total=sonar_pings(log)) as advance:
                returns = collect(log, config.map, spacing=spacing, box=box, register=mc.register_sweeps, advance=advance)
            georef = log.georef
            pcd = filtered(returns, spacing, mc)
            mesh = surface(pcd, spacing, mc, box)
            colours = height_colours(mesh)
            views, textured = _texture(log, mesh, colours, box, config, out) if mc.texture else (0, 0.0)
        if not views:
            write_coloured_mesh(out, np.asarray(mesh.vertices), np.asarray(mesh.triangles), colours)
        write_ply_points(out / "returns.ply", np.asarray(pcd.points))
        stats = {"frame": returns.frame, "georef": georef.as_dict() if georef is not None else None,
                 "object": mc.object, "box": None if box is None else [np.round(b, 3).tolist() for b in box],
                 "spacing_m": spacing, "returns": int(returns.stats.hits), "returns_in_region": int(returns.counts.sum()),
                 "points_thinned": int(len(returns.points)), "points_kept": int(len(pcd.points)),
                 "pings": int(len(returns.footprints)),
                 "registration": None if returns.registration is None else {
                     "sweeps": len(returns.registration.corrections), "pairs": returns.registration.pairs,
                     "shift_rms_m": round(returns.registration.shift_rms_m, 4)}, "triangles": int(len(mesh.triangles)), "texture_views": views,
                 "textured_share": textured}
        if "truth" in inputs:
            stats.update(_accuracy(mesh, returns, dive.truth, box, spacing))
        if "photogrammetry" in inputs:
            stats["photogrammetry"] = compare(mesh, photo, spacing=2 * spacing, box=box)
        stats["seconds"] = round(time.perf_counter() - t0, 2)
        write_json(out / "metrics.json", stats)

    cfg = {"ingest": as_dict(config.ingest), "map": as_dict(config.map), "model": as_dict(mc)}
    return ws.run_step(STEP, inputs=inputs, config=cfg, build=build, force=force)


def _texture(log, mesh, colours: np.ndarray, box, config: Config, out: Path) -> tuple[int, float]:
    """Bake the dive's photographs onto the range model where they saw it (navigation poses: the model is in the
    navigation's frame), the rest in its height colours; writes the model files and returns (images used, share
    of the faces textured from one). (0, 0.0): the dive has no cameras, or none sees the model — the caller
    writes the height-coloured model."""
    if log.topic_for(Role.STEREO_LEFT, required=False) is None:
        return 0, 0.0
    work = out / "work"
    try:
        try:
            images = from_dive(log, work, config.reconstruct, region=box)
        except ReconstructionError:
            return 0, 0.0
        keep = np.unique(np.linspace(0, len(images.names) - 1, min(config.model.texture_views, len(images.names))).astype(int))
        mesh.vertex_colors = o3d.utility.Vector3dVector(colours / 255.0)
        corners, faces, uv, texture, view = bake(mesh, [images.paths()[i] for i in keep],
                                           [images.world_from_left[i] for i in keep], images.left,
                                           config.model.texture_size, config.reconstruct.max_depth)
        export(out, corners, faces, uv, texture)
        return int(len(keep)), round(float(np.mean(view >= 0)), 4)
    finally:
        shutil.rmtree(work, ignore_errors=True)


def _accuracy(mesh, returns: Returns, truth: Path, box, spacing: float) -> dict:
    """The model against the true scene in the evaluation box (the object's, else the true objects'): registered
    onto the truth by ICP (so the F-scores measure shape; placement_error says how far that moved it), recall on
    the true surface the sonar could see."""
    scene = o3d.io.read_triangle_mesh(str(truth / "scene.ply"))
    eval_box = box or true_objects_box(truth, 1.0) or (np.asarray(mesh.get_min_bound()), np.asarray(mesh.get_max_bound()))
    local = scene.crop(o3d.geometry.AxisAlignedBoundingBox(*eval_box))
    pts = meshes.sample(local, meshes.sample_count(local, TRUTH_SPACING))
    seen = pts[seen_by_sensor(pts, scene, returns, thickness=max(2 * spacing, 0.1))]
    refine = meshes.refine_registration(meshes.sample(mesh, ICP_SAMPLES), seen, max_distance=0.3)
    registered = o3d.geometry.TriangleMesh(mesh)
    registered.transform(refine)
    registered = registered.crop(o3d.geometry.AxisAlignedBoundingBox(*eval_box))
    return {**meshes.placement_error(np.asarray(mesh.vertices), refine), **meshes.evaluate(registered, scene, seen, taus=TAUS),
            "truth_samples_seen": int(len(seen)), "truth_samples": int(len(pts)),
            "evaluation_box": [np.round(eval_box[0], 3).tolist(), np.round(eval_box[1], 3).tolist()]}
