"""Structure from motion with pycolmap: SIFT, sequential + spatial matching, the stereo pair as a rig with its
fixed baseline (metric scale), navigation position priors (the model comes out in the dive's world frame)."""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Iterator
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pycolmap
from scipy.spatial import cKDTree

from auvpost.io.records import CameraCalibration
from auvpost.photogrammetry.config import Mapper, ReconstructConfig
from auvpost.photogrammetry.errors import ReconstructionError
from auvpost.photogrammetry.images import ImageSet
from auvpost.progress import progress


NOMINAL_STAND_OFF = 3.5  # the median viewing distance the length defaults are set for (photo passes 3 m above the
# object's top, the camera tilted 25°): a model of arbitrary scale is brought to it


@dataclass
class SparseModel:
    reconstruction: pycolmap.Reconstruction
    world_from_left: dict[str, np.ndarray]  # image name → 4 × 4 pose of the left camera (registered images)
    registered: int  # images (left and right) registered
    images: int
    seconds: dict[str, float]
    metric: bool  # scale from a rig baseline or priors; False: arbitrary

    def moved(self, transform: np.ndarray) -> SparseModel:
        """The same model in another frame (4 × 4 rigid: new ← current)."""
        rec = pycolmap.Reconstruction(self.reconstruction)
        rec.transform(pycolmap.Sim3d(1.0, pycolmap.Rotation3d(transform[:3, :3]), transform[:3, 3]))
        return replace(self, reconstruction=rec, world_from_left={n: transform @ p for n, p in self.world_from_left.items()})

    def frames_moved(self, names: set[str], transform: np.ndarray) -> SparseModel:
        """The model with these frames, their images and the SfM points they observe moved (4 × 4 rigid: new ←
        current): a group of frames that shares no SfM point with the others."""
        rec = pycolmap.Reconstruction(self.reconstruction)
        frames, points = set(), set()
        for im in rec.images.values():
            if frame_name(im.name) in names:
                frames.add(im.frame_id)
                points.update(p.point3D_id for p in im.points2D if p.has_point3D())
        current_from_new = np.linalg.inv(transform)
        inverse = pycolmap.Rigid3d(pycolmap.Rotation3d(current_from_new[:3, :3]), current_from_new[:3, 3])
        for fid in frames:
            rec.frames[fid].rig_from_world = rec.frames[fid].rig_from_world * inverse
        for pid in points:
            rec.points3D[pid].xyz = transform[:3, :3] @ rec.points3D[pid].xyz + transform[:3, 3]
        return replace(self, reconstruction=rec, world_from_left={
            n: transform @ p if n in names else p for n, p in self.world_from_left.items()})


# ROS CameraInfo distortion models → (COLMAP camera model, its distortion coefficients in ROS / OpenCV order).
# plumb_bob is k1 k2 p1 p2 k3: COLMAP's OPENCV holds all but k3, so a non-zero k3 takes FULL_OPENCV (k4–k6 = 0);
# rational_polynomial is k1 k2 p1 p2 k3 k4 k5 k6 (FULL_OPENCV); equidistant is the fisheye k1 k2 k3 k4.
_MODELS = {"plumb_bob": ("OPENCV", 4, "FULL_OPENCV", 8), "rational_polynomial": ("FULL_OPENCV", 8, "FULL_OPENCV", 8),
           "equidistant": ("OPENCV_FISHEYE", 4, "OPENCV_FISHEYE", 4)}
_ALIASES = {"": "plumb_bob", "radtan": "plumb_bob", "fisheye": "equidistant"}


def frame_name(image_name: str) -> str:
    """The frame (ImageSet name) a COLMAP image belongs to: 'left/NAME' and 'right/NAME' are both frame NAME."""
    return image_name.split("/", 1)[-1]


def colmap_camera(cal) -> pycolmap.Camera:
    """The COLMAP camera of a calibration with every distortion coefficient kept: missing trailing coefficients are
    zero, none is dropped or invented (a model that cannot hold them is a ReconstructionError)."""
    name = _ALIASES.get(cal.distortion_model, cal.distortion_model)
    if name not in _MODELS:
        raise ReconstructionError(f"distortion model '{cal.distortion_model}' is not supported",
                                  hint=f"supported: {', '.join(_MODELS)} (ROS CameraInfo names)")
    short, n_short, full, n_full = _MODELS[name]
    d = np.asarray(cal.D, float).ravel()
    if len(d) > n_full and np.any(d[n_full:] != 0):
        raise ReconstructionError(f"{len(d)} distortion coefficients for {name}, which has {n_full}",
                                  hint="check the calibration's distortion_model and D")
    d = np.concatenate([d[:n_full], np.zeros(max(0, n_full - len(d)))])
    model, n = (short, n_short) if not np.any(d[n_short:]) else (full, n_full)
    k = np.asarray(cal.K, float)
    return pycolmap.Camera(model=model, width=cal.width, height=cal.height,
                           params=[k[0, 0], k[1, 1], k[0, 2], k[1, 2], *d[:n]])


_RADIAL_FROM = {"SIMPLE_PINHOLE": 3, "PINHOLE": 4, "SIMPLE_RADIAL": 3, "RADIAL": 3}  # index of k1 in the params


def calibration_of_camera(cam: pycolmap.Camera) -> CameraCalibration:
    """The inverse of colmap_camera for the models it makes (a mono folder's self-calibrated camera)."""
    model = str(cam.model).rsplit(".", 1)[-1]
    p = np.asarray(cam.params, float)
    K = cam.calibration_matrix()
    if model == "OPENCV_FISHEYE":
        name, d = "equidistant", p[4:8]
    elif model in ("OPENCV", "FULL_OPENCV"):
        d = np.concatenate([p[4:], np.zeros(12 - len(p))])
        name, d = ("rational_polynomial", d) if np.any(d[5:]) else ("plumb_bob", d[:5])
    elif model in _RADIAL_FROM:  # what COLMAP self-calibrates: radial terms k1 [k2] after f cx cy (or fx fy cx cy)
        radial = p[_RADIAL_FROM[model]:]
        name, d = "plumb_bob", np.concatenate([radial, np.zeros(5 - len(radial))])
    else:
        raise ReconstructionError(f"COLMAP camera model {model} has no CameraInfo equivalent here")
    return CameraCalibration(cam.width, cam.height, K, d, np.eye(3), np.hstack([K, np.zeros((3, 1))]), name, "camera")


@contextlib.contextmanager
def colmap_log(path: Path) -> Iterator[None]:
    """COLMAP's (glog's) messages go to the file path for the length of the block, none to the terminal (only a
    fatal one still reaches stderr). glog names its file with a time stamp; it is renamed to path at the end."""
    log = pycolmap.logging
    log.logtostderr = log.alsologtostderr = False
    log.stderrthreshold = 3  # FATAL
    prefix = f"{path}."
    log.set_log_destination(log.INFO, prefix)
    for level in (log.WARNING, log.ERROR, log.FATAL):
        log.set_log_destination(level, "")  # one file for every severity, not one per severity
    try:
        yield
    finally:
        written = sorted(path.parent.glob(f"{path.name}.*"))
        if written:
            os.replace(written[-1], path)


def apply_rig(images: ImageSet, database: pycolmap.Database) -> None:
    """A stereo pair's images (left/, right/) as one rig with its calibrated right ← left transform (COLMAP's
    rig configuration); nothing for a single camera."""
    if not (images.stereo and images.right_from_left is not None):
        return
    rig = pycolmap.RigConfig()
    ref, other = pycolmap.RigConfigCamera(), pycolmap.RigConfigCamera()
    ref.ref_sensor, ref.image_prefix = True, "left/"
    other.ref_sensor, other.image_prefix = False, "right/"
    rfl = images.right_from_left
    other.cam_from_rig = pycolmap.Rigid3d(pycolmap.Rotation3d(rfl[:3, :3]), rfl[:3, 3])
    if images.right is not None:
        other.camera = colmap_camera(images.right)
    rig.cameras = [ref, other]
    pycolmap.apply_rig_config([rig], database)


def run_sfm(images: ImageSet, work: Path, config: ReconstructConfig) -> SparseModel:
    """Extract, match and map; returns the largest model. COLMAP's log: work/colmap.log."""
    with colmap_log(work / "colmap.log"), progress("SfM: extract, match, map", total=3) as advance:
        return _run_sfm(images, work, config, advance=advance)


def image_size(path: Path) -> tuple[int, int]:
    """(width, height) of an image file, from its header."""
    from PIL import Image

    with Image.open(path) as im:
        return im.size


def first_octave(config: ReconstructConfig, longer_side: int) -> int:
    """SIFT's first octave for images whose longer side is longer_side px (config.sift_first_octave where set)."""
    if config.sift_first_octave is not None:
        return config.sift_first_octave
    return -1 if longer_side < config.sift_upsample_below else 0


def _run_sfm(images: ImageSet, work: Path, config: ReconstructConfig, *, advance) -> SparseModel:
    db = work / "database.db"
    db.unlink(missing_ok=True)
    seconds: dict[str, float] = {}
    reader = pycolmap.ImageReaderOptions()
    known = images.left is not None
    if known:
        camera = colmap_camera(images.left)
        reader.camera_model = str(camera.model).rsplit(".", 1)[-1]
        reader.camera_params = ",".join(str(v) for v in camera.params)
    extraction = pycolmap.FeatureExtractionOptions()
    extraction.num_threads = -1
    extraction.sift.max_num_features = config.sift_max_features
    extraction.sift.first_octave = first_octave(config, max(image_size(images.paths()[0])))
    names = [f"left/{n}" for n in images.names] + ([f"right/{n}" for n in images.names] if images.stereo else [])
    t0 = time.perf_counter()
    pycolmap.extract_features(db, images.root, image_names=names, camera_mode=pycolmap.CameraMode.PER_FOLDER,
                              reader_options=reader, extraction_options=extraction)
    seconds["extract"] = time.perf_counter() - t0
    advance(1)
    priors = images.priors
    # a single camera's scale comes from the priors: the dead reckoning's smooth relative motion gives it, not
    # the filtered navigation's USBL jumps (2 % on a 9 m window of a held-out dive against 0.6 %); the model is then
    # placed on the filtered navigation by a rigid fit
    relative = not images.stereo and images.relative_priors is not None
    if relative:
        priors = images.relative_priors
    with pycolmap.Database.open(db) as database:
        apply_rig(images, database)
        if priors is not None:
            by_name = {im.name: im for im in database.read_all_images()}
            cov = np.eye(3) * config.prior_sigma ** 2
            for n, c in zip(images.names, priors):
                im = by_name[f"left/{n}"]
                database.write_pose_prior(pycolmap.PosePrior(corr_data_id=im.data_id, position=np.asarray(c, float),
                                                             position_covariance=cov,
                                                             coordinate_system=pycolmap.PosePriorCoordinateSystem.CARTESIAN))
    if config.mapper == Mapper.NAVIGATION and images.stereo and images.right_from_left is not None \
            and images.world_from_left is not None:
        rec = _map_from_navigation(images, db, work, seconds, config, advance)
        _place_rigidly(rec, images)
        return _sparse_model(rec, len(names), seconds, metric=True)
    t0 = time.perf_counter()
    seq = pycolmap.SequentialPairingOptions()
    seq.overlap = config.sequential_overlap
    pycolmap.match_sequential(db, pairing_options=seq)
    if priors is not None and config.spatial_neighbors > 0:
        spatial = pycolmap.SpatialPairingOptions()
        spatial.max_num_neighbors, spatial.max_distance, spatial.ignore_z = config.spatial_neighbors, config.spatial_max_distance, False
        pycolmap.match_spatial(db, pairing_options=spatial)
    seconds["match"] = time.perf_counter() - t0
    advance(1)
    opts = _mapping_options(fixed_intrinsics=known)
    if priors is not None:
        opts.use_prior_position = True
    t0 = time.perf_counter()
    (work / "sparse").mkdir(exist_ok=True)
    if config.mapper == Mapper.GLOBAL:
        glob = pycolmap.GlobalPipelineOptions()
        glob.num_threads, glob.random_seed = -1, 0
        models = pycolmap.global_mapping(db, images.root, work / "sparse", glob)
    elif known or _has_focal_prior(db):
        models = pycolmap.incremental_mapping(db, images.root, work / "sparse", opts)
    else:
        models = _self_calibrated_mapping(db, images, work, opts)
    seconds["map"] = time.perf_counter() - t0
    advance(1)
    if not models:
        raise ReconstructionError("SfM registered no images", hint="check the overlap of the images and their texture")
    rec = _largest(models)
    if images.stereo and images.right_from_left is not None:
        _restore_rig_scale(rec, float(np.linalg.norm(images.right_from_left[:3, 3])))
    if relative:
        _place_rigidly(rec, images)
    metric = images.right_from_left is not None or priors is not None
    if not metric:
        _normalise_scale(rec)
    return _sparse_model(rec, len(names), seconds, metric=metric)


# horizontal fields of view (deg) the self-calibration starts from, one short mapping each: COLMAP starts at a focal
# length of 1.2 × the image's larger side (45° across 640 px) and refines it into the nearest minimum, which on a
# nearly planar, forward-moving sequence need not be the true one (730 px for the true 457 on a held-out mono dive, where
# every start from 58° or wider found 457 px, at half the reprojection error)
SELF_CALIBRATION_FOV_DEG = (40.0, 60.0, 80.0, 100.0)
SELF_CALIBRATION_REGISTERED = 0.95  # a start must register this share of the best one's images to be chosen
SELF_CALIBRATION_IMAGES = 16  # the images each start maps (a few seconds each); the chosen cameras then start the
# mapping of them all


def _largest(models: dict) -> pycolmap.Reconstruction:
    return max(models.values(), key=lambda r: r.num_reg_images())


def _has_focal_prior(db: Path) -> bool:
    """Whether a camera's focal length came from the images (EXIF) rather than COLMAP's guess."""
    with pycolmap.Database.open(db) as database:
        return any(c.has_prior_focal_length for c in database.read_all_cameras())


def _self_calibrated_mapping(db: Path, images: ImageSet, work: Path, opts) -> dict:
    """Images without a calibration or a focal prior: incremental mapping of SELF_CALIBRATION_IMAGES consecutive
    images from the middle of the set from each SELF_CALIBRATION_FOV_DEG start (the intrinsics refined); the
    cameras of lowest mean reprojection error among the starts that register nearly the most images then start
    the mapping of every image (their focal length; the rest refined again from zero distortion)."""
    middle = max(0, (len(images.names) - SELF_CALIBRATION_IMAGES) // 2)
    opts.image_names = [f"left/{n}" for n in images.names[middle:middle + SELF_CALIBRATION_IMAGES]]
    runs = []
    for fov in SELF_CALIBRATION_FOV_DEG:
        _set_cameras(db, lambda camera: camera.width / 2.0 / np.tan(np.deg2rad(fov) / 2.0))
        out = work / "sparse" / f"fov_{fov:.0f}"
        out.mkdir(parents=True, exist_ok=True)
        models = pycolmap.incremental_mapping(db, images.root, out, opts)
        if models:
            rec = _largest(models)
            runs.append((rec.num_reg_images(), rec.compute_mean_reprojection_error(), rec))
    opts.image_names = []
    if not runs:
        return {}
    most = max(r[0] for r in runs)
    best = min((r for r in runs if r[0] >= SELF_CALIBRATION_REGISTERED * most), key=lambda r: r[1])[2]
    focal = {c.camera_id: float(np.mean(np.asarray(c.params)[c.focal_length_idxs()])) for c in best.cameras.values()}
    _set_cameras(db, lambda camera: focal.get(camera.camera_id))
    return pycolmap.incremental_mapping(db, images.root, work / "sparse", opts)


def _set_cameras(db: Path, focal) -> None:
    """Every camera of the database starts from focal(camera) px (None: as it is)."""
    with pycolmap.Database.open(db) as database:
        for camera in database.read_all_cameras():
            if focal(camera) is None:
                continue
            params = np.asarray(camera.params, float)
            params[camera.focal_length_idxs()] = focal(camera)
            camera.params = params
            database.update_camera(camera)


def _sparse_model(rec: pycolmap.Reconstruction, images: int, seconds: dict[str, float], *, metric: bool) -> SparseModel:
    poses = {}
    for im in rec.images.values():
        if im.has_pose and im.name.startswith("left/"):
            m = np.eye(4)
            m[:3, :4] = _cam_from_world(im).matrix()
            poses[frame_name(im.name)] = np.linalg.inv(m)
    return SparseModel(rec, poses, rec.num_reg_images(), images, seconds, metric=metric)


def _mapping_options(*, fixed_intrinsics: bool) -> pycolmap.IncrementalPipelineOptions:
    opts = pycolmap.IncrementalPipelineOptions()
    opts.num_threads = -1
    opts.random_seed = 0
    opts.ba_refine_sensor_from_rig = False
    if fixed_intrinsics:
        opts.ba_refine_focal_length = opts.ba_refine_principal_point = opts.ba_refine_extra_params = False
    return opts


# the navigation's poses are off by centimetres from frame to frame (a pixel or two at the stand-off, more after a
# USBL fix): the first triangulation accepts tracks at twice COLMAP's 2° / 4 px; the bundle adjustment (Cauchy
# loss, its scale 1 px) then moves the frames, and the points are triangulated again at COLMAP's defaults
_LOOSE_ANGLE, _LOOSE_REPROJECTION = 4.0, 8.0
_BA_ITERATIONS = 10  # the Cauchy adjustment from poses this close converges in fewer (the sample: 4-7)


def _map_from_navigation(images: ImageSet, db: Path, work: Path, seconds: dict[str, float],
                         config: ReconstructConfig, advance) -> pycolmap.Reconstruction:
    """SfM for a calibrated rig with navigation poses: match each frame's stereo pair and triangulate it at the
    navigation pose; match the frames where one's points fall in the other's image; triangulate every track; bundle
    adjust (rig fixed, intrinsics fixed) and triangulate again. A frame left with fewer observations than COLMAP
    registers an image with is dropped."""
    t0 = time.perf_counter()
    _match_pairs(db, [(f"left/{n}", f"right/{n}") for n in images.names], work / "pairs_rig.txt")
    rig_only = _triangulate(_posed_reconstruction(db, images), db, images, work / "sparse_rig", loose=True)
    pairs = _overlapping_frames(rig_only, images, config)
    _match_pairs(db, [(f"left/{images.names[a]}", f"left/{images.names[b]}") for a, b in pairs], work / "pairs_frames.txt")
    seconds["match"] = time.perf_counter() - t0
    advance(1)
    t0 = time.perf_counter()
    rec = _triangulate(_posed_reconstruction(db, images), db, images, work / "sparse_loose", loose=True)
    _bundle_adjust(rec)
    rec = _triangulate(rec, db, images, work / "sparse", loose=False)
    _bundle_adjust(rec)
    minimum = _mapping_options(fixed_intrinsics=True).mapper.abs_pose_min_num_inliers
    for frame_id, frame in list(rec.frames.items()):
        if frame.has_pose and _observations(rec, frame) < minimum:
            rec.deregister_frame(frame_id)
    seconds["map"] = time.perf_counter() - t0
    advance(1)
    if rec.num_reg_images() == 0:
        raise ReconstructionError("SfM registered no images", hint="check the overlap of the images and their texture")
    return rec


def _match_pairs(db: Path, pairs: list[tuple[str, str]], path: Path) -> None:
    path.write_text("".join(f"{a} {b}\n" for a, b in pairs))
    pairing = pycolmap.ImportedPairingOptions()
    pairing.match_list_path = path
    pycolmap.match_image_pairs(db, pairing_options=pairing)


def _posed_reconstruction(db: Path, images: ImageSet) -> pycolmap.Reconstruction:
    """The database's rigs, cameras, frames and images, every frame at its left camera's navigation pose."""
    rec = pycolmap.Reconstruction()
    index = {n: i for i, n in enumerate(images.names)}
    with pycolmap.Database.open(db) as database:
        for camera in database.read_all_cameras():
            rec.add_camera(camera)
        for rig in database.read_all_rigs():
            rec.add_rig(rig)
        by_id = {im.image_id: im for im in database.read_all_images()}
        for frame in database.read_all_frames():
            left = next(by_id[d.id].name for d in frame.data_ids if by_id[d.id].name.startswith("left/"))
            cam_from_world = np.linalg.inv(images.world_from_left[index[frame_name(left)]])
            frame.rig_from_world = pycolmap.Rigid3d(pycolmap.Rotation3d(cam_from_world[:3, :3]), cam_from_world[:3, 3])
            rec.add_frame(frame)
        for image in by_id.values():
            rec.add_image(image)
    for frame_id in rec.frames:
        rec.register_frame(frame_id)
    return rec


def _triangulate(rec: pycolmap.Reconstruction, db: Path, images: ImageSet, out: Path, *, loose: bool) -> pycolmap.Reconstruction:
    opts = _mapping_options(fixed_intrinsics=True)
    if loose:
        tri = opts.triangulation
        tri.create_max_angle_error = tri.continue_max_angle_error = _LOOSE_ANGLE
        tri.merge_max_reproj_error = tri.complete_max_reproj_error = _LOOSE_REPROJECTION
        tri.ignore_two_view_tracks = False  # a stereo pair's own points
        opts.mapper.filter_max_reproj_error = _LOOSE_REPROJECTION
    out.mkdir(parents=True, exist_ok=True)
    return pycolmap.triangulate_points(rec, db, images.root, out, options=opts)


def _overlapping_frames(rec: pycolmap.Reconstruction, images: ImageSet, config: ReconstructConfig) -> list[tuple[int, int]]:
    """Frame pairs (i < j) to match: for each frame the view_neighbors frames of most overlap, where overlap is the
    smaller of the shares of each frame's rig points that fall in the other's image (navigation poses). Only frames
    whose rig points' spheres about their centres intersect are tried, so a long dive costs no n² projections."""
    cal = images.left
    n = len(images.names)
    points = [np.zeros((0, 3))] * n
    index = {f"left/{name}": i for i, name in enumerate(images.names)}
    for im in rec.images.values():
        if im.name in index:
            points[index[im.name]] = observed_xyz(rec, im)
    cams = np.linalg.inv(images.world_from_left)
    centres = images.world_from_left[:, :3, 3]
    reach = np.array([np.linalg.norm(p - c, axis=1).max() if len(p) else 0.0 for p, c in zip(points, centres)])
    tree = cKDTree(centres)
    share = {}
    for i in range(n):
        if len(points[i]) == 0:
            continue
        near = [j for j in tree.query_ball_point(centres[i], reach[i] + reach.max())
                if j != i and np.linalg.norm(centres[j] - centres[i]) <= reach[i] + reach[j]]
        if not near:
            continue
        xyz = np.einsum("nij,pj->npi", cams[near, :3, :3], points[i]) + cams[near, None, :3, 3]
        z = xyz[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            u = cal.K[0, 0] * xyz[..., 0] / z + cal.K[0, 2]
            v = cal.K[1, 1] * xyz[..., 1] / z + cal.K[1, 2]
        inside = np.mean((z > 0) & (u >= 0) & (u < cal.width) & (v >= 0) & (v < cal.height), axis=1)
        share.update({(i, j): float(f) for j, f in zip(near, inside)})
    ranked: dict[int, list[tuple[float, int]]] = {}
    for (i, j), f in share.items():
        mutual = min(f, share.get((j, i), 0.0))
        if mutual >= config.view_overlap:
            ranked.setdefault(i, []).append((-mutual, j))
    return sorted({(min(i, j), max(i, j)) for i, best in ranked.items() for _, j in sorted(best)[:config.view_neighbors]})


def _observations(rec: pycolmap.Reconstruction, frame: pycolmap.Frame) -> int:
    """The SfM points a frame's images observe, all its cameras together."""
    return sum(rec.image(d.id).num_points3D for d in frame.data_ids)


def _bundle_adjust(rec: pycolmap.Reconstruction) -> None:
    """Poses and points refined, the rig and the intrinsics held (calibrated). The gauge is the best-observed
    frame, held where it is, and the rig's baseline: COLMAP's two-camera gauge would also fix the distance from
    one camera to another, which, between two frames, is the navigation's (tests/photogrammetry/test_sfm.py)."""
    ba = pycolmap.BundleAdjustmentOptions()
    ba.refine_focal_length = ba.refine_principal_point = ba.refine_extra_params = False
    ba.refine_sensor_from_rig = False
    ba.print_summary = False
    ba.ceres.loss_function_type = pycolmap.LossFunctionType.CAUCHY
    ba.ceres.solver_options.max_num_iterations = _BA_ITERATIONS
    config = pycolmap.BundleAdjustmentConfig()
    for image_id in rec.reg_image_ids():
        config.add_image(image_id)
    anchor = max((f for f in rec.frames.values() if f.has_pose), key=lambda f: _observations(rec, f))
    config.set_constant_rig_from_world_pose(anchor.frame_id)
    pycolmap.create_default_bundle_adjuster(ba, config, rec).solve()


def _cam_from_world(im: pycolmap.Image) -> pycolmap.Rigid3d:
    """An image's pose (a method in pycolmap ≥ 3.12, an attribute before)."""
    return im.cam_from_world() if callable(im.cam_from_world) else im.cam_from_world


def observed_xyz(rec: pycolmap.Reconstruction, image: pycolmap.Image) -> np.ndarray:
    """(N, 3) world positions of the SfM points an image observes."""
    return np.array([rec.points3D[p.point3D_id].xyz for p in image.points2D if p.has_point3D()]).reshape(-1, 3)


def centres(rec: pycolmap.Reconstruction) -> dict[str, np.ndarray]:
    """Image name → camera centre (world), for the registered images."""
    return {im.name: _cam_from_world(im).inverse().translation for im in rec.images.values() if im.has_pose}


def _restore_rig_scale(rec: pycolmap.Reconstruction, baseline: float) -> None:
    """Scale the model so that its stereo pairs are the calibrated baseline apart. COLMAP aligns a model to its
    position priors by a similarity, which scales the rig with it (its baseline then stays fixed in the bundle
    adjustment): 3 % long on a held-out dive. The scale is about the cameras' centroid, which the priors placed."""
    at = centres(rec)
    pairs = [(at[n], at["left/" + n[6:]]) for n in at if n.startswith("right/") and "left/" + n[6:] in at]
    if not pairs or baseline <= 0:
        return
    scale = baseline / float(np.median([np.linalg.norm(r - left) for r, left in pairs]))
    c0 = np.mean(list(at.values()), axis=0)
    rec.transform(pycolmap.Sim3d(scale, pycolmap.Rotation3d(np.eye(3)), (1.0 - scale) * c0))


def _normalise_scale(rec: pycolmap.Reconstruction) -> None:
    """Scale a model of arbitrary scale (images alone) so that its median viewing distance is NOMINAL_STAND_OFF:
    every length of the configuration (voxel, depth range, tolerances) then means for it what it means for the
    dives it was set on, and its units stay arbitrary (metrics.json says so)."""
    depths = []
    for im in rec.images.values():
        if im.has_pose:
            pose = _cam_from_world(im).matrix()
            depths.append(observed_xyz(rec, im) @ pose[2, :3] + pose[2, 3])
    median = float(np.median(np.concatenate(depths))) if depths else 0.0
    if median > 0:
        rec.transform(pycolmap.Sim3d(NOMINAL_STAND_OFF / median, pycolmap.Rotation3d(np.eye(3)), np.zeros(3)))


def _place_rigidly(rec: pycolmap.Reconstruction, images: ImageSet) -> None:
    """Move the model (rotation and translation, its scale kept) so that its left cameras best fit the filtered
    navigation's centres."""
    at = centres(rec)
    names = [n for n in images.names if f"left/{n}" in at]
    if len(names) < 3:
        return
    index = {n: i for i, n in enumerate(images.names)}
    src = np.array([at[f"left/{n}"] for n in names])
    dst = images.priors[[index[n] for n in names]]
    _, r, _ = similarity(src, dst)
    t = dst.mean(0) - r @ src.mean(0)
    rec.transform(pycolmap.Sim3d(1.0, pycolmap.Rotation3d(r), t))


def similarity(src: np.ndarray, dst: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """Umeyama: (s, R, t) minimising Σ ||dst − (s R src + t)||²."""
    ms, md = src.mean(0), dst.mean(0)
    x, y = src - ms, dst - md
    u, sig, vt = np.linalg.svd(y.T @ x / len(src))
    d = np.eye(3)
    d[2, 2] = np.sign(np.linalg.det(u @ vt))
    r = u @ d @ vt
    s = float(np.trace(np.diag(sig) @ d) / (x ** 2).sum(1).mean())
    return s, r, md - s * r @ ms
