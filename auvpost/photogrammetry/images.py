"""The images of a reconstruction: taken from a dive log (stereo pairs, calibrations, navigation priors) or from a
folder of images, selected (time window, region, blur, emptiness), corrected, and written for SfM."""

from __future__ import annotations

import csv
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from auvpost.errors import read_yaml
from auvpost.geometry import project_to_camera
from auvpost.io.records import CameraCalibration, Role
from auvpost.photogrammetry.config import ReconstructConfig
from auvpost.photogrammetry.correction import correct, sharpness
from auvpost.photogrammetry.errors import ReconstructionError
from auvpost.io.nav import camera_poses
from auvpost.progress import progress

IMAGE_EXTENSIONS = (".jpg", ".jpeg", ".png", ".tif", ".tiff")
BLUR_WINDOW = 9  # images around each one that its sharpness is compared with


@dataclass
class ImageSet:
    """Images written under `root` as left/NAME (and right/NAME for stereo pairs), in time order."""

    root: Path
    names: list[str]  # file names shared by left/ and right/
    stereo: bool
    left: CameraCalibration | None
    right: CameraCalibration | None
    right_from_left: np.ndarray | None  # 4 × 4: left camera frame → right camera frame
    priors: np.ndarray | None  # (N, 3) world centres of the left camera from navigation (m)
    times: np.ndarray | None
    world_from_left: np.ndarray | None = None  # (N, 4, 4) navigation poses of the left camera
    body_from_left: np.ndarray | None = None  # 4 × 4 camera mount (dive logs)
    total: int = 0  # images offered before the selection
    dropped: dict[str, int] = field(default_factory=dict)
    relative_priors: np.ndarray | None = None  # (N, 3) left-camera centres from the dead reckoning (dive logs that
    # have it): smooth relative motion, for a single camera's scale

    def paths(self, side: str = "left") -> list[Path]:
        return [self.root / side / n for n in self.names]


REGION_SPACING = 0.25  # m between the points of a region that a frame must see one of


def _grid(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """(N, 3) points filling the box, REGION_SPACING or closer apart, its corners included."""
    axes = [np.linspace(a, b, max(2, int(np.ceil((b - a) / REGION_SPACING)) + 1)) for a, b in zip(lo, hi)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)


def _sees_any(world_from_cam: np.ndarray, cal: CameraCalibration, points: np.ndarray, reach: float) -> bool:
    """Some of the points is in the image within reach (along the ray): a frame that sees only the object's end
    still photographs it, and leaving it out would leave that end with fewer views than its middle."""
    _, dist, z, u, v = project_to_camera(points, world_from_cam, cal.K)
    return bool(np.any((z > 0) & (dist <= reach) & (u >= 0) & (u < cal.width) & (v >= 0) & (v < cal.height)))


def _write(path: Path, img: np.ndarray) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), img, [cv2.IMWRITE_JPEG_QUALITY, 95]):
        raise ReconstructionError(f"cannot write {path}", hint="check the disk space of the workspace")


def _drop_poor(root: Path, names: list[str], measures: list[tuple[float, float]], stereo: bool,
               config: ReconstructConfig) -> tuple[list[int], dict[str, int]]:
    sharp = np.array([m[0] for m in measures])
    grey = np.array([m[1] for m in measures])
    empty = grey < config.empty_std
    # sharpness depends on what is in view: compare each image with its neighbours in time, not with the dive
    half = BLUR_WINDOW // 2
    local = np.array([np.median(sharp[max(0, i - half):i + half + 1][~empty[max(0, i - half):i + half + 1]])
                      if (~empty[max(0, i - half):i + half + 1]).any() else 0.0 for i in range(len(sharp))])
    blurred = ~empty & (sharp < config.blur_ratio * local)
    for i in np.flatnonzero(empty | blurred):
        for side in ("left", "right") if stereo else ("left",):
            (root / side / names[i]).unlink(missing_ok=True)
    return [i for i in range(len(names)) if not (empty[i] or blurred[i])], {"blurred": int(blurred.sum()), "empty": int(empty.sum())}


def from_dive(log, root: Path, config: ReconstructConfig, *, region: tuple[np.ndarray, np.ndarray] | None) -> ImageSet:
    """Stereo pairs, or a single camera's images, of the log (streamed), with the left camera's navigation pose at
    each image."""
    left, right, body_from_left, body_from_right = log.stereo_rig()
    stereo = right is not None
    track = log.nav_track()
    dead_reckoning = log.dead_reckoning_track() if not stereo else None
    names, times, poses, measures, total, outside = [], [], [], [], 0, 0
    region_points = None if region is None else _grid(region[0] - config.region_margin, region[1] + config.region_margin)
    total_pairs = sum(t.count for t in log.topics() if t.name == log.topic_for(Role.STEREO_LEFT))
    with progress("reading images", total=total_pairs) as advance:
        for frame in log.stereo(start=config.start, stop=config.stop):
            total += 1
            advance(1)
            if not track.covered(np.array([frame.t]))[0]:
                outside += 1
                continue
            cams = camera_poses(track, body_from_left, np.array([frame.t]), left)
            pose = cams.world_from_camera(0)
            if region_points is not None and not _sees_any(pose, left, region_points, config.max_depth):
                outside += 1
                continue
            name = f"{len(names):06d}.jpg"
            for side, img in (("left", frame.left), ("right", frame.right)) if stereo else (("left", frame.left),):
                _write(root / side / name, correct(img, config.clahe_clip) if config.correct else img)
            measures.append(sharpness(frame.left))
            names.append(name)
            times.append(frame.t)
            poses.append(pose)
    if not names:
        raise ReconstructionError(f"no image of {log.path} is selected ({total} offered, {outside} outside the "
                                  "time window, region or navigation)", hint="widen --start/--stop or check --object")
    keep, dropped = _drop_poor(root, names, measures, stereo, config)
    dropped["outside_selection"] = outside
    poses_arr, times_kept = np.array(poses)[keep], np.array(times)[keep]
    relative = None
    if dead_reckoning is not None and dead_reckoning.covered(times_kept).all():
        relative = camera_poses(dead_reckoning, body_from_left, times_kept, left).centres
    return ImageSet(root, [names[i] for i in keep], stereo, left, right,
                    np.linalg.inv(body_from_right) @ body_from_left if stereo else None, poses_arr[:, :3, 3],
                    times_kept, poses_arr, body_from_left, total, dropped, relative_priors=relative)


def load_calibration(path: Path) -> tuple[CameraCalibration, np.ndarray | None]:
    """calibration.yaml: width, height, K (9 numbers), D and distortion_model (optional: plumb_bob, rational_polynomial
    or equidistant, as ROS CameraInfo names them), right_from_left (16 numbers) or baseline (m)."""
    data = read_yaml(path, what="calibration", error=ReconstructionError, hint="see docs/reconstruct.md")
    try:
        K = np.asarray(data["K"], float).reshape(3, 3)
        D = np.asarray(data.get("D", [0, 0, 0, 0, 0]), float)
        cal = CameraCalibration(int(data["width"]), int(data["height"]), K, D, np.eye(3), np.hstack([K, np.zeros((3, 1))]),
                                str(data.get("distortion_model", "plumb_bob")), "camera")
        rfl = None
        if "right_from_left" in data:
            rfl = np.asarray(data["right_from_left"], float).reshape(4, 4)
        elif "baseline" in data:
            rfl = np.eye(4)
            rfl[0, 3] = -float(data["baseline"])
    except (KeyError, TypeError, ValueError) as err:
        raise ReconstructionError(f"{path}: invalid calibration ({err})", hint="see docs/reconstruct.md") from None
    return cal, rfl


def load_poses(path: Path) -> dict[str, list[float]]:
    """poses.csv: name, x, y, z (camera centre priors in a world frame, m) → {image name: [x, y, z]}."""
    priors = {}
    try:
        with Path(path).open(newline="") as fh:
            for row in csv.DictReader(fh):
                try:
                    xyz = [float(row["x"]), float(row["y"]), float(row["z"])]
                    if row["name"] is None or not np.all(np.isfinite(xyz)):
                        raise ValueError("a missing name or a non-finite coordinate")
                except (KeyError, TypeError, ValueError) as err:
                    raise ReconstructionError(f"{path}: bad row {row} ({err})", hint="columns: name, x, y, z") from None
                priors[row["name"]] = xyz
    except (OSError, UnicodeDecodeError, csv.Error) as err:
        raise ReconstructionError(f"cannot read {path}: {err}", hint="a CSV file with columns name, x, y, z") from None
    return priors


def from_folder(folder: Path, root: Path, config: ReconstructConfig) -> ImageSet:
    """A folder of images: left/ and right/ with the same names (stereo), or images directly in it (mono); an
    optional calibration.yaml and poses.csv (name, x, y, z: camera centre priors in a world frame, m)."""
    stereo = (folder / "left").is_dir() and (folder / "right").is_dir()
    src = folder / "left" if stereo else folder
    files = sorted(p for p in src.iterdir() if p.suffix.lower() in IMAGE_EXTENSIONS)
    if stereo:
        files = [p for p in files if (folder / "right" / p.name).exists()]
    if len(files) < 3:
        raise ReconstructionError(f"{folder} holds {len(files)} usable images", hint="give at least 3 images (jpg, png, tif)")
    cal, rfl = load_calibration(folder / "calibration.yaml") if (folder / "calibration.yaml").exists() else (None, None)
    priors_by_name = load_poses(folder / "poses.csv") if (folder / "poses.csv").exists() else {}
    names, measures = [], []
    for p in files:
        imgs = {"left": cv2.imread(str(p))}
        if stereo:
            imgs["right"] = cv2.imread(str(folder / "right" / p.name))
        if any(v is None for v in imgs.values()):
            raise ReconstructionError(f"cannot read image {p}", hint="check the file")
        name = p.stem + ".jpg"
        for side, img in imgs.items():
            _write(root / side / name, correct(img, config.clahe_clip) if config.correct else img)
        measures.append(sharpness(imgs["left"]))
        names.append((name, p.name))
    keep, dropped = _drop_poor(root, [n for n, _ in names], measures, stereo, config)
    kept = [names[i] for i in keep]
    priors = np.array([priors_by_name[o] for _, o in kept]) if priors_by_name and all(o in priors_by_name for _, o in kept) else None
    return ImageSet(root, [n for n, _ in kept], stereo, cal, cal if stereo else None, rfl if stereo else None, priors, None,
                    None, None, len(files), dropped)
