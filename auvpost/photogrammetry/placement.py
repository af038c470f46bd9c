"""The model delivered in an object's own frame: the SfM cameras of the frames `auvpost reference` referenced are
fitted onto the vehicle poses it found in the object's frame (its CP fits), so the model sits on the object's CP
model within the referencing's centimetres instead of the navigation's and the object database's decimetres."""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from auvpost.photogrammetry.errors import ReconstructionError

MIN_FRAMES = 3  # referenced frames the fit needs
TIME_TOLERANCE = 2e-3  # s between an image's stamp and a referenced frame's


@dataclass(frozen=True)
class Placement:
    object_from_world: np.ndarray  # 4 × 4, rigid: the model's frame → the object's
    object_id: str
    frames: int  # referenced frames fitted
    residual_rms_m: float  # of the fitted vehicle positions


def referenced_poses(frames_csv: Path, object_id: str | None) -> tuple[str, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(object id, t, vehicle positions in its frame, headings (rad), position σ) of the referenced frames in
    reference/frames.csv;
    of `object_id`, else of the object referenced in the most frames."""
    try:
        with Path(frames_csv).open(newline="") as fh:
            rows = [r for r in csv.DictReader(fh) if r.get("referenced") == "1"]
    except (OSError, csv.Error) as err:
        raise ReconstructionError(f"cannot read {frames_csv}: {err}", hint="run `auvpost reference` on this dive first") from None
    ids = [r["cp_set"].split("/")[0] for r in rows]
    if object_id is None and ids:
        object_id = max(sorted(set(ids)), key=ids.count)
    rows = [r for r, i in zip(rows, ids) if i == object_id]
    if len(rows) < MIN_FRAMES:
        raise ReconstructionError(f"{frames_csv} has {len(rows)} referenced frames of object {object_id}; the model's "
                                  f"placement in its frame needs {MIN_FRAMES}", hint="deliver in the map frame (frame: map)")
    t = np.array([float(r["t"]) for r in rows])
    xyz = np.array([[float(r["x"]), float(r["y"]), float(r["z"])] for r in rows])
    yaw = np.radians([float(r["yaw_deg"]) for r in rows])
    sigma = np.array([float(r["position_sigma_m"]) for r in rows])
    return object_id, t, xyz, yaw, sigma


def gravity_aligned_fit(src: np.ndarray, dst: np.ndarray, yaw_offsets: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """4 × 4 rotation about z and translation taking the vehicle positions src onto dst. Both frames have z up (the
    navigation's world and the object's frame), so a yaw and an offset are all there is to find. The yaw is the
    weighted circular mean of the per-frame heading differences (rad): the CP fits' headings are good to a few
    tenths of a degree, where positions along a few metres of one pass would leave it a degree off (10 cm over
    the model); the offset is then the weighted mean of dst − R src."""
    w = weights / weights.sum()
    yaw = np.arctan2(w @ np.sin(yaw_offsets), w @ np.cos(yaw_offsets))
    c, s = np.cos(yaw), np.sin(yaw)
    out = np.eye(4)
    out[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
    out[:3, 3] = w @ (dst - src @ out[:3, :3].T)
    return out


def place_in_object_frame(frames_csv: Path, object_id: str | None, times: np.ndarray,
                          world_from_body: dict[int, np.ndarray]) -> Placement:
    """The placement from the referenced frames whose image is registered (world_from_body: image index → the SfM
    vehicle pose, 4 × 4), weighted by the referencing's 1 / σ²."""
    object_id, t, xyz, yaw, sigma = referenced_poses(frames_csv, object_id)
    src, dst, offsets, weight = [], [], [], []
    for ti, p, heading, s in zip(t, xyz, yaw, sigma):
        i = int(np.argmin(np.abs(times - ti)))
        if abs(times[i] - ti) <= TIME_TOLERANCE and i in world_from_body:
            pose = world_from_body[i]
            src.append(pose[:3, 3])
            dst.append(p)
            offsets.append(heading - np.arctan2(pose[1, 0], pose[0, 0]))
            weight.append(1.0 / max(s, 1e-3) ** 2)
    if len(src) < MIN_FRAMES:
        raise ReconstructionError(f"{len(src)} of the images reconstructed were referenced to object {object_id}; the "
                                  f"placement needs {MIN_FRAMES}", hint="widen --start/--stop or deliver in the map frame")
    src, dst = np.array(src), np.array(dst)
    fit = gravity_aligned_fit(src, dst, np.array(offsets), np.array(weight))
    residual = src @ fit[:3, :3].T + fit[:3, 3] - dst
    return Placement(fit, object_id, len(src), float(np.sqrt(np.mean(np.sum(residual ** 2, axis=1)))))
