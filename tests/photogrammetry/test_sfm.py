"""The navigation mapper's bundle adjustment on a synthetic rig whose truth is known exactly: its scale is the
rig's calibrated baseline, whatever the navigation's own scale between frames."""

from __future__ import annotations

import numpy as np
import pycolmap

from auvpost.photogrammetry.sfm import _bundle_adjust

WIDTH, HEIGHT, FOCAL, BASELINE = 640, 480, 457.0, 0.2


def _posed_rig(navigation_scale: float, seed: int = 3) -> tuple[pycolmap.Reconstruction, np.ndarray]:
    """Eight frames of a two-camera rig 0.6 m apart along x over points 3–4 m below, observed with 0.3 px of noise;
    the frames start at the true centres scaled by navigation_scale (a navigation stretched between frames, 5 mm of
    noise), the points 1 cm off. Returns the reconstruction and the true centres."""
    rng = np.random.default_rng(seed)
    rec = pycolmap.Reconstruction()
    for camera_id in (1, 2):
        rec.add_camera(pycolmap.Camera(model="PINHOLE", width=WIDTH, height=HEIGHT, camera_id=camera_id,
                                       params=[FOCAL, FOCAL, WIDTH / 2, HEIGHT / 2]))
    rig = pycolmap.Rig(rig_id=1)
    rig.add_ref_sensor(pycolmap.sensor_t(type=pycolmap.SensorType.CAMERA, id=1))
    rig.add_sensor(pycolmap.sensor_t(type=pycolmap.SensorType.CAMERA, id=2),
                   pycolmap.Rigid3d(pycolmap.Rotation3d(np.eye(3)), [-BASELINE, 0.0, 0.0]))
    rec.add_rig(rig)
    frames = 8
    centres = np.array([[0.6 * i, 0.0, 0.0] for i in range(frames)])
    points = np.column_stack([rng.uniform(-1.5, 0.6 * frames + 1.0, 600), rng.uniform(-1.5, 1.5, 600),
                              rng.uniform(3.0, 4.0, 600)])
    navigation = centres * navigation_scale + rng.normal(0.0, 0.005, centres.shape)
    images, seen = [], {}
    for f in range(frames):
        frame = pycolmap.Frame(frame_id=f + 1, rig_id=1)
        for k, camera_id in enumerate((1, 2)):
            image_id = 2 * f + 1 + k
            cam = points - centres[f] - [BASELINE * k, 0.0, 0.0]
            uv = FOCAL * cam[:, :2] / cam[:, 2:] + [WIDTH / 2, HEIGHT / 2]
            inside = np.flatnonzero((uv[:, 0] > 0) & (uv[:, 0] < WIDTH) & (uv[:, 1] > 0) & (uv[:, 1] < HEIGHT))
            image = pycolmap.Image(name=f"{('left', 'right')[k]}/{f}", camera_id=camera_id, image_id=image_id,
                                   keypoints=uv[inside] + rng.normal(0.0, 0.3, (len(inside), 2)))
            image.frame_id = f + 1
            frame.add_data_id(image.data_id)
            images.append(image)
            seen[image_id] = inside
        frame.rig_from_world = pycolmap.Rigid3d(pycolmap.Rotation3d(np.eye(3)), -navigation[f])
        rec.add_frame(frame)
    for image in images:
        rec.add_image(image)
    for frame_id in rec.frames:
        rec.register_frame(frame_id)
    for p, xyz in enumerate(points):
        track = pycolmap.Track()
        for image_id, inside in seen.items():
            j = np.flatnonzero(inside == p)
            if len(j):
                track.add_element(image_id, int(j[0]))
        if track.length() >= 2:
            point_id = rec.add_point3D(xyz + rng.normal(0.0, 0.01, 3), track)
            for element in track.elements:
                rec.image(element.image_id).set_point3D_for_point2D(element.point2D_idx, point_id)
    return rec, centres


def test_the_rigs_baseline_sets_the_scale_not_the_navigation():
    rec, truth = _posed_rig(navigation_scale=1.02)
    _bundle_adjust(rec)
    centres = np.array([rec.frames[f + 1].rig_from_world.inverse().translation for f in range(len(truth))])
    # every frame's distance from the first, not only the span: COLMAP's gauge of two cameras (of two frames) left
    # them up to 3 % off here
    got = np.linalg.norm(centres[1:] - centres[0], axis=1)
    want = np.linalg.norm(truth[1:] - truth[0], axis=1)
    assert np.abs(got / want - 1.0).max() < 0.002, got / want


def test_sift_upsamples_small_images_only_unless_told(tmp_path):
    from PIL import Image

    from auvpost.photogrammetry.config import ReconstructConfig
    from auvpost.photogrammetry.sfm import first_octave, image_size

    Image.new("L", (1280, 720)).save(tmp_path / "big.png")
    assert image_size(tmp_path / "big.png") == (1280, 720)
    auto = ReconstructConfig()
    assert first_octave(auto, 640) == -1 and first_octave(auto, 1280) == 0
    assert first_octave(ReconstructConfig(sift_first_octave=-1), 1280) == -1
    assert first_octave(ReconstructConfig(sift_first_octave=0), 640) == 0
