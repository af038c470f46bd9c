"""`auvpost reconstruct`: images → SfM → dense TSDF → cleaned, textured mesh in WS/reconstruct/ (docs/reconstruct.md)."""

from __future__ import annotations

import shutil
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import open3d as o3d

from auvpost.config import Config, as_dict
from auvpost.geometry import matrix_to_quat
from auvpost.io.bag import DiveLog, find_log
from auvpost.io.dive import DiveInput
from auvpost.io.errors import IngestError
from auvpost.io.objects import object_box
from auvpost.io.workspace import StepResult, Workspace, write_json, write_text
from auvpost import meshes
from auvpost.photogrammetry import metrics
from auvpost.photogrammetry.dense import fuse
from auvpost.photogrammetry.groups import tie_groups
from auvpost.photogrammetry.errors import ReconstructionError
from auvpost.photogrammetry.config import DeliveryFrame
from auvpost.photogrammetry.images import ImageSet, from_dive, from_folder
from auvpost.photogrammetry.placement import Placement, place_in_object_frame
from auvpost.photogrammetry.sfm import calibration_of_camera, run_sfm, similarity
from auvpost.photogrammetry.texture import bake, export
from auvpost.io.nav import camera_poses
from auvpost.io.truth import load_trajectory, true_object_poses, true_objects_box

STEP = "reconstruct"
EVAL_MARGIN = 0.5  # m around the true objects' boxes: the region the accuracy is measured in




def _is_log(path: Path) -> bool:
    try:
        find_log(path)
        return True
    except IngestError:
        return False


def run(source: Path, ws: Workspace, config: Config, *, objects: Path | None = None, truth: Path | None = None,
        force: bool = False) -> StepResult:
    """Reconstruct the object(s) seen in a dive log or an image folder."""
    rc = config.reconstruct
    source = Path(source)
    is_log = _is_log(source)
    dive = DiveInput.resolve(source, objects=objects, truth=truth) if is_log else None
    if dive is not None:
        objects, truth = dive.objects, dive.truth
    inputs = {"source": dive.log if dive is not None else source}
    if rc.object and (ws.step_dir("map") / "detections.json").exists():
        inputs["detections"] = ws.step_dir("map") / "detections.json"
    if truth is not None:
        inputs["truth"] = Path(truth) / "trajectory.csv"
    frames_csv = ws.step_dir("reference") / "frames.csv"
    if rc.frame == DeliveryFrame.OBJECT:
        if dive is None:
            raise ReconstructionError("frame: object needs a dive log (the referenced frames are matched by time)",
                                      hint="give the dive, or deliver a folder's model in its own frame (frame: map)")
        if not frames_csv.exists():
            raise ReconstructionError(f"frame: object needs the referencing of this dive ({frames_csv} is missing)",
                                      hint="run `auvpost reference` on the dive into the same workspace first")
        inputs["reference"] = frames_csv

    def build(out: Path) -> None:
        t_start = time.perf_counter()
        work = out / "work"
        region = object_box(rc.object, objects=objects, detections=ws.step_dir("map") / "detections.json") if rc.object else None
        if dive is not None:
            with DiveLog(dive.log, options=config.ingest) as log:
                images = from_dive(log, work / "images", rc, region=region)
        else:
            images = from_folder(source, work / "images", rc)
        sparse = run_sfm(images, work, rc)
        groups = None
        if rc.tie_groups:
            t0 = time.perf_counter()
            sparse, groups = tie_groups(images, sparse, rc)
            groups["seconds"] = round(time.perf_counter() - t0, 2)
        box = None
        if region is not None and rc.crop_to_object:
            box = (region[0] - rc.region_margin, region[1] + rc.region_margin)
        placement, measured = None, images
        if rc.frame == DeliveryFrame.OBJECT:
            placement = _placement(frames_csv, rc, images, sparse)
            to_object = placement.object_from_world
            sparse = sparse.moved(to_object)
            box = _box_in(to_object, box) if box is not None else None
            images = replace(images, priors=images.priors @ to_object[:3, :3].T + to_object[:3, 3],
                             world_from_left=to_object @ images.world_from_left)
        (out / "sparse").mkdir()
        sparse.reconstruction.write(str(out / "sparse"))
        t0 = time.perf_counter()
        raw = fuse(images, sparse, rc)
        mesh = meshes.clean(raw, rc.target_triangles, box)
        t_dense = time.perf_counter() - t0
        if len(mesh.triangles) == 0:
            raise ReconstructionError("the dense reconstruction is empty", hint="check max_depth and the image overlap")
        names = [n for n in images.names if n in sparse.world_from_left]
        poses = [sparse.world_from_left[n] for n in names]
        t0 = time.perf_counter()
        cal = images.left if images.left is not None else calibration_of_camera(next(iter(sparse.reconstruction.cameras.values())))
        corners, faces, uv, texture, _ = bake(mesh, [images.root / "left" / n for n in names], poses, cal,
                                           rc.texture_size, rc.max_depth)
        export(out, corners, faces, uv, texture)
        t_texture = time.perf_counter() - t0
        _write_cameras(out / "cameras.csv", images, sparse)
        stats = {
            "images_total": images.total * (2 if images.stereo else 1), "images_selected": sparse.images,
            "images_registered": sparse.registered, "registered_share": round(sparse.registered / max(sparse.images, 1), 4),
            "dropped": images.dropped, "stereo": images.stereo, "metric_scale": sparse.metric,
            "triangles": len(mesh.triangles), "sparse_points": sparse.reconstruction.num_points3D(),
            "seconds_sfm": {k: round(v, 2) for k, v in sparse.seconds.items()}, "seconds_dense": round(t_dense, 2),
            "seconds_texture": round(t_texture, 2), "frame": "map" if images.priors is not None else "model",
        }
        if groups is not None:
            stats["sfm_groups"] = groups
        if placement is None:
            stats.update(_scale_and_accuracy(images, sparse, mesh, truth, box, rc.max_depth))
        else:
            stats.update({"frame": f"object {placement.object_id}", "placement_frames": placement.frames,
                          "placement_residual_m": round(placement.residual_rms_m, 4)})
            # scored in the world through the object's true pose: what is off is the delivered model's placement
            poses = true_object_poses(Path(truth) / "objects.json") if truth and (Path(truth) / "objects.json").exists() else {}
            to_world = poses.get(placement.object_id)
            if to_world is None:
                stats.update(_scale_and_accuracy(images, sparse, mesh, None, box, rc.max_depth))
            else:
                world_mesh = o3d.geometry.TriangleMesh(mesh)
                world_mesh.transform(to_world)
                stats.update(_scale_and_accuracy(measured, sparse.moved(to_world), world_mesh, truth,
                                                 _box_in(to_world, box) if box is not None else None, rc.max_depth))
        stats["seconds"] = round(time.perf_counter() - t_start, 2)
        o3d.io.write_triangle_mesh(str(work / "mesh_vertex_colours.ply"), mesh)
        shutil.rmtree(work / "images")
        write_json(out / "metrics.json", stats)

    cfg = {"ingest": as_dict(config.ingest), "reconstruct": as_dict(rc)}
    return ws.run_step(STEP, inputs=inputs, config=cfg, build=build, force=force)


def _placement(frames_csv: Path, rc, images: ImageSet, sparse) -> Placement:
    body_from_left_inv = np.linalg.inv(images.body_from_left)
    world_from_body = {i: sparse.world_from_left[n] @ body_from_left_inv for i, n in enumerate(images.names)
                       if n in sparse.world_from_left}
    object_id = rc.object if rc.object not in (None, "detected") else None
    return place_in_object_frame(frames_csv, object_id, images.times, world_from_body)


def _box_in(transform: np.ndarray, box) -> tuple[np.ndarray, np.ndarray]:
    """The axis-aligned box around a box's corners moved by transform (4 × 4)."""
    corners = np.array([[x, y, z] for x in (box[0][0], box[1][0]) for y in (box[0][1], box[1][1])
                        for z in (box[0][2], box[1][2])])
    moved = corners @ transform[:3, :3].T + transform[:3, 3]
    return moved.min(0), moved.max(0)


def _write_cameras(path: Path, images: ImageSet, sparse) -> None:
    """name, t, refined x y z qx qy qz qw (left camera → world) and the navigation prior x y z, per registered image."""
    rows = ["name,t,x,y,z,qx,qy,qz,qw,nav_x,nav_y,nav_z,nav_difference_m"]
    for i, n in enumerate(images.names):
        pose = sparse.world_from_left.get(n)
        if pose is None:
            continue
        q = matrix_to_quat(pose[:3, :3])
        t = f"{images.times[i]:.3f}" if images.times is not None else ""
        nav = images.priors[i] if images.priors is not None else None
        tail = ",,," if nav is None else f"{nav[0]:.4f},{nav[1]:.4f},{nav[2]:.4f},{np.linalg.norm(pose[:3, 3] - nav):.4f}"
        rows.append(f"{n},{t},{pose[0, 3]:.4f},{pose[1, 3]:.4f},{pose[2, 3]:.4f},{q[0]:.6f},{q[1]:.6f},{q[2]:.6f},{q[3]:.6f},{tail}")
    write_text(path, "\n".join(rows) + "\n")


def _scale_and_accuracy(images: ImageSet, sparse, mesh, truth: Path | None, box, max_depth: float) -> dict:
    """Scale error of the model (against the true camera centres, else the navigation's) and, with the truth, the
    registered model's accuracy against the surfaces the cameras could see."""
    names = [n for n in images.names if n in sparse.world_from_left]
    model_c = np.array([sparse.world_from_left[n][:3, 3] for n in names])
    index = {n: i for i, n in enumerate(images.names)}
    out: dict = {"scale_error": None, "scale_reference": None}
    reference = None
    if truth is not None and images.times is not None and (Path(truth) / "trajectory.csv").exists():
        track = load_trajectory(Path(truth) / "trajectory.csv")
        true = camera_poses(track, images.body_from_left, images.times, images.left).centres  # the true camera centres
        reference, kind = true[[index[n] for n in names]], "truth"
    elif images.priors is not None:
        reference, kind = images.priors[[index[n] for n in names]], "navigation"
    if reference is None or len(model_c) < 3:
        return {**out, "scale_reference": "none (arbitrary scale)" if not sparse.metric else "none"}
    s, r, t = similarity(model_c, reference)
    out["scale_error"], out["scale_reference"] = round(abs(s - 1.0), 6), kind
    out["camera_position_rmse_m"] = round(float(np.sqrt(np.mean(np.sum((model_c @ (s * r).T + t - reference) ** 2, 1)))), 4)
    if kind != "truth" or not (Path(truth) / "scene.ply").exists():
        return out
    align = np.eye(4)
    align[:3, :3], align[:3, 3] = s * r, t
    registered = o3d.geometry.TriangleMesh(mesh)
    registered.transform(align)
    poses = [align @ sparse.world_from_left[n] for n in names]
    poses = [np.block([[p[:3, :3] / s, p[:3, 3:4]], [np.zeros((1, 3)), np.ones((1, 1))]]) for p in poses]
    scene = o3d.io.read_triangle_mesh(str(Path(truth) / "scene.ply"))
    eval_box = box if box is not None else true_objects_box(Path(truth), EVAL_MARGIN)
    if eval_box is None:
        eval_box = (np.asarray(registered.get_min_bound()), np.asarray(registered.get_max_bound()))
    truth_pts = metrics.visible_samples(scene, poses, images.left, max_depth, eval_box)
    sample = meshes.sample(registered, 200_000)
    refine = meshes.refine_registration(sample, truth_pts)
    registered.transform(refine)
    out.update(meshes.placement_error(np.asarray(mesh.vertices), refine @ align))
    registered = registered.crop(o3d.geometry.AxisAlignedBoundingBox(*eval_box))
    return {**out, **meshes.evaluate(registered, scene, truth_pts), "truth_samples": int(len(truth_pts)),
            "evaluation_box": [np.round(eval_box[0], 3).tolist(), np.round(eval_box[1], 3).tolist()]}
