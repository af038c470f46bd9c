"""Dense geometry on the CPU for any registered image set (a stereo rig, a single camera, a folder of photographs):
OpenCV SGBM between each frame and its neighbour views (and a rig's own pair) → depth, checked across views →
Open3D TSDF (VoxelBlockGrid) → marching cubes. Memory follows the TSDF volume, not the images."""

from __future__ import annotations

import os
import threading
from collections import deque
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace

import cv2
import numpy as np
import open3d as o3d

from auvpost.photogrammetry.config import ReconstructConfig, SgbmMode
from auvpost.photogrammetry.errors import ReconstructionError
from auvpost.photogrammetry.images import ImageSet
from auvpost.photogrammetry.sfm import SparseModel, calibration_of_camera, observed_xyz
from auvpost.photogrammetry.visibility import seen_within
from auvpost.progress import progress
from auvpost.vision.stereo import Rectifier

MIN_DEPTH_PIXELS = 2000  # fewer valid depths: the pair adds nothing
CHECKED_AGREE = 2  # a single camera's depth is kept where this many estimates agree (geometric consistency)
NEAR_MARGIN = 0.8  # motion stereo searches down to this × the nearest depth of the reference station (the rig's, or
# its SfM points')

SGBM_MODES = {SgbmMode.EIGHT_PATHS: cv2.STEREO_SGBM_MODE_HH, SgbmMode.FIVE_PATHS: cv2.STEREO_SGBM_MODE_SGBM,
              SgbmMode.THREE_WAY: cv2.STEREO_SGBM_MODE_SGBM_3WAY}


def _disparity(sgbm, left: np.ndarray, right: np.ndarray, pad: int) -> np.ndarray:
    """SGBM disparity (px) of a rectified pair. Both images are padded on the left by the disparity range first,
    so that the left band of the image, which SGBM leaves empty, gets the disparities its content has within the
    right image (black padding matches nothing)."""
    grow = lambda img: cv2.copyMakeBorder(img, 0, 0, pad, 0, cv2.BORDER_CONSTANT, value=0)  # noqa: E731
    return sgbm.compute(grow(left), grow(right))[:, pad:].astype(np.float32) / 16.0


def _sgbm(config: ReconstructConfig, min_disparity: int, disparities: int):
    b = config.sgbm_block
    return cv2.StereoSGBM_create(minDisparity=min_disparity, numDisparities=disparities, blockSize=b,
                                 P1=int(config.sgbm_p1 * 3 * b ** 2), P2=int(config.sgbm_p2 * 3 * b ** 2),
                                 uniquenessRatio=config.sgbm_uniqueness, speckleWindowSize=100, speckleRange=2,
                                 mode=SGBM_MODES[config.sgbm_mode])


def _range_per_depth(K: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """(H, W): range along each pixel's ray per unit depth."""
    v, u = np.indices(shape)
    return np.sqrt(((u - K[0, 2]) / K[0, 0]) ** 2 + ((v - K[1, 2]) / K[1, 1]) ** 2 + 1.0)


def _depth_from_disparity(disp: np.ndarray, focal_baseline: float, min_disparity: int, range_per_depth: np.ndarray,
                          max_range: float) -> np.ndarray:
    """depth = f·b / disparity where SGBM found one and the range along the pixel's ray is within max_range."""
    depth = np.where(disp > max(min_disparity, 1.0), focal_baseline / np.maximum(disp, 1e-6), 0.0)
    depth[depth * range_per_depth > max_range] = 0.0
    return depth.astype(np.float32)


class PairDepth:
    """Depth maps of rectified stereo pairs: SGBM, depth = f·b / disparity where the range along the pixel's ray is
    within the fusion range. With `right_depth`, each pair also gives the right image's depth map (SGBM on the mirrored
    pair): the right camera sees past the left one's occlusions, which are the vertical faces seen from above."""

    def __init__(self, rect: Rectifier, config: ReconstructConfig) -> None:
        self.rect, self.config = rect, config
        self.disparities = int(np.ceil(rect.K[0, 0] * rect.baseline / config.min_depth / 16.0)) * 16
        self.sgbm = _sgbm(config, 0, self.disparities)
        self.range_per_depth = _range_per_depth(rect.K, rect.left_maps[0].shape)
        self.left_from_right = np.eye(4)
        self.left_from_right[0, 3] = rect.baseline  # the rectified right camera sits at +b along the rectified left x

    def _depth(self, disp: np.ndarray) -> np.ndarray:
        return _depth_from_disparity(disp, self.rect.K[0, 0] * self.rect.baseline, 0, self.range_per_depth,
                                     self.config.fusion_range)

    def views(self, left: np.ndarray, right: np.ndarray) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """[(depth, image, 4 × 4 rectified-left ← view camera)] of one rectified pair."""
        pad = self.disparities
        out = [(self._depth(_disparity(self.sgbm, left, right, pad)), left, np.eye(4))]
        if self.config.right_depth:
            mirrored = _disparity(self.sgbm, cv2.flip(right, 1), cv2.flip(left, 1), pad)
            out.append((self._depth(cv2.flip(mirrored, 1)), right, self.left_from_right))
        return out


class MotionDepth:
    """Depth maps from two stations (motion stereo): a pinhole image and one of another registered frame,
    re-rectified about the baseline between their centres, matched by SGBM. For a rig the stations are a few times
    its baseline apart, so a surface 3–5 m away gets a few times finer depth (σ ∝ z² / baseline) than from the rig
    alone; for a single camera it is the only depth."""

    def __init__(self, K: np.ndarray, width: int, height: int, config: ReconstructConfig) -> None:
        self.K, self.kinv, self.size, self.config = K, np.linalg.inv(K), (width, height), config
        u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
        self.pixels = np.stack([u.ravel(), v.ravel(), np.ones(u.size)])
        self.corners = np.array([[0, width, 0, width], [0, 0, height, height], [1.0, 1.0, 1.0, 1.0]])

    @staticmethod
    def _rectify_about(baseline: np.ndarray, axes: np.ndarray) -> np.ndarray:
        """World ← rectified camera rotation: x along the baseline, z the mean optical axis made orthogonal to it."""
        x = baseline / np.linalg.norm(baseline)
        z = axes - (axes @ x) * x
        z /= np.linalg.norm(z)
        return np.stack([x, np.cross(z, x), z], axis=1)

    def pairs_with(self, pose_a: np.ndarray, pose_b: np.ndarray, depth: float) -> bool:
        """Whether two stations (world ← camera) see a point `depth` away along a's axis under a triangulation
        angle within [dense_min_angle, dense_max_angle], their optical axes within motion_max_angle."""
        cfg = self.config
        b = float(np.linalg.norm(pose_b[:3, 3] - pose_a[:3, 3]))
        angle = np.rad2deg(2.0 * np.arctan2(b / 2.0, depth))
        cos = float(pose_a[:3, 2] @ pose_b[:3, 2])
        return cfg.dense_min_angle <= angle <= cfg.dense_max_angle and cos >= np.cos(np.deg2rad(cfg.motion_max_angle))

    def depth(self, reference: tuple[np.ndarray, np.ndarray], source: tuple[np.ndarray, np.ndarray], nearest: float):
        """The reference station's depth in its own camera (K, its pose), from (pinhole image, world ← camera) of
        the reference and of the source station and the nearest depth to search; None when the two stations
        coincide or their re-rectified images would grow too large."""
        (img_a, pose_a), (img_b, pose_b) = reference, source
        cfg = self.config
        base = pose_b[:3, 3] - pose_a[:3, 3]
        b = float(np.linalg.norm(base))
        if b < 1e-6 * max(cfg.fusion_range, 1e-9):
            return None
        r_wn = self._rectify_about(base, pose_a[:3, 2] + pose_b[:3, 2])
        f = self.K[0, 0]
        rots = [r_wn.T @ pose[:3, :3] @ self.kinv for pose in (pose_a, pose_b)]
        warped = np.hstack([r @ self.corners for r in rots])
        if (warped[2] <= 0).any():  # part of an image would turn behind the re-rectified camera
            return None
        warped = warped[:2] / warped[2] * f
        lo, hi = warped.min(1), warped.max(1)
        if (hi - lo).max() > cfg.motion_max_extent * max(self.size):
            return None
        size = (int(np.ceil(hi[0] - lo[0])), int(np.ceil(hi[1] - lo[1])))
        K = np.array([[f, 0, -lo[0]], [0, f, -lo[1]], [0, 0, 1.0]])
        homographies = [K @ r for r in rots]
        rect = [cv2.warpPerspective(img, h, size, flags=cv2.INTER_LINEAR) for img, h in zip((img_a, img_b), homographies)]
        inside = np.full(self.size[::-1], 255, np.uint8)
        shrink = np.ones((cfg.sgbm_block, cfg.sgbm_block), np.uint8)
        masks = [cv2.erode(cv2.warpPerspective(inside, h, size, flags=cv2.INTER_NEAREST), shrink) > 0 for h in homographies]
        lo_d = int(np.floor(f * b / cfg.fusion_range))
        num = int(np.ceil((f * b / nearest - lo_d) / 16.0)) * 16
        disp = _disparity(_sgbm(cfg, lo_d, num), rect[0], rect[1], lo_d + num)
        # where both the pixel and its match lie inside the warped images
        rows, cols = np.indices(masks[0].shape)
        match = np.clip(np.rint(cols - disp).astype(int), 0, size[0] - 1)
        depth = _depth_from_disparity(disp, f * b, lo_d, _range_per_depth(K, masks[0].shape), cfg.fusion_range)
        depth[~(masks[0] & masks[1][rows, match])] = 0.0
        # resampled from the re-rectified camera into the station's own (same centre: depth scales by the rays' z ratio)
        ray = homographies[0] @ self.pixels
        shape = self.size[::-1]
        back = cv2.remap(depth, (ray[0] / ray[2]).reshape(shape).astype(np.float32),
                         (ray[1] / ray[2]).reshape(shape).astype(np.float32), cv2.INTER_NEAREST, borderValue=0)
        return (back / ray[2].reshape(shape)).astype(np.float32)


def _depth_sigma(depth: np.ndarray, baseline, focal: float, config: ReconstructConfig) -> np.ndarray:
    """σ_z = z² σ_d / (f b) of a stereo depth from a pair `baseline` m apart (ALGORITHMS.md §4)."""
    return depth ** 2 * config.sgbm_sigma_disparity / (focal * baseline)


def combine_depths(estimates: list[tuple[np.ndarray, float]], focal: float, config: ReconstructConfig, *,
                   min_agree: int = 1) -> np.ndarray:
    """One depth map from several of the same camera, each (depth, baseline of the stereo pair that gave it; 0 where
    none). Each estimate has σ_z = z² σ_d / (f b), at least half a voxel. Two agree when they differ by less than
    `motion_gate` × the σ of their difference; per pixel, the estimate that most others agree with anchors (ties:
    the one whose agreeing estimates weigh most, weight 1 / σ²), and the depth is the inverse-variance mean of those
    that agree with it. A long baseline's false match (a repeated texture, a view too different) is left out where
    two others agree, and its fine depth is kept wherever they agree with it. A pixel whose anchor has fewer than
    `min_agree` agreeing estimates (itself included) gets none: 2 is the geometric consistency check of a single
    camera, whose every estimate is a match that another view must confirm."""
    depth = np.stack([d for d, _ in estimates])
    baseline = np.array([b for _, b in estimates])[:, None, None]
    valid = depth > 0
    variance = np.maximum(_depth_sigma(depth, baseline, focal, config), config.voxel / 2) ** 2
    weight = np.where(valid, 1.0 / variance, 0.0)
    agree = (valid[:, None] & valid[None, :]
             & ((depth[:, None] - depth[None, :]) ** 2 < config.motion_gate ** 2 * (variance[:, None] + variance[None, :])))
    support = (agree * weight[None, :]).sum(axis=1)
    anchor = np.argmax(agree.sum(axis=1) + support / (weight.sum(0) + 1e-12), axis=0)  # most agree; then weight
    members = np.take_along_axis(agree, anchor[None, None], axis=0)[0] * weight
    total = np.where((members > 0).sum(0) >= min_agree, members.sum(0), 0.0)
    return np.where(total > 0, (members * depth).sum(0) / np.maximum(total, 1e-12), 0.0).astype(np.float32)


class _Frames:
    """The registered frames' pinhole images (a rig's rectified pair, or a single camera's undistorted image), read
    on demand; the `keep` most recently read are held (a frame is matched with its neighbours, which are mostly
    near it in time), so memory does not grow with the number of images."""

    def __init__(self, images: ImageSet, rect: Rectifier | None, undistort, *, keep: int) -> None:
        self.images, self.rect, self.undistort, self.keep, self.held = images, rect, undistort, keep, {}
        self.lock = threading.Lock()

    def frame(self, name: str) -> tuple[np.ndarray, ...]:
        with self.lock:
            return self._frame(name)

    def _frame(self, name: str) -> tuple[np.ndarray, ...]:
        if name not in self.held:
            left = cv2.imread(str(self.images.root / "left" / name))
            if self.rect is not None:
                self.held[name] = self.rect.rectify(left, cv2.imread(str(self.images.root / "right" / name)))
            else:
                self.held[name] = (cv2.remap(left, *self.undistort, cv2.INTER_LINEAR),)
            while len(self.held) > self.keep:
                self.held.pop(next(iter(self.held)))
        return self.held[name]


def undistortion_maps(cal) -> tuple[np.ndarray, np.ndarray]:
    """Maps from a camera's distorted image to the pinhole image of the same K."""
    size = (cal.width, cal.height)
    if cal.distortion_model in ("equidistant", "fisheye"):
        return cv2.fisheye.initUndistortRectifyMap(cal.K, np.asarray(cal.D, float)[:4], np.eye(3), cal.K, size, cv2.CV_32FC1)
    return cv2.initUndistortRectifyMap(cal.K, np.asarray(cal.D, float), None, cal.K, size, cv2.CV_32FC1)


def view_depths(sparse: SparseModel, names: list[str], cameras: list[np.ndarray]) -> list[np.ndarray]:
    """Per registered left image, the depths (along its optical axis) of the SfM points it observes."""
    rec = sparse.reconstruction
    by_name = {im.name: im for im in rec.images.values()}
    out = []
    for name, camera in zip(names, cameras):
        out.append((observed_xyz(rec, by_name[f"left/{name}"]) - camera[:3, 3]) @ camera[:3, 2])
    return out


def choose_neighbours(sparse: SparseModel, names: list[str], stations: list[np.ndarray], depth: list[float],
                      motion: MotionDepth, count: int) -> list[list[int]]:
    """Per registered frame, the `count` other frames that share the most SfM points with its left image among
    those that pair with it (`MotionDepth.pairs_with` at its median depth), as COLMAP and OpenMVS choose their
    neighbour views."""
    rec = sparse.reconstruction
    index = {f"left/{n}": i for i, n in enumerate(names)}
    seen_by: dict[int, list[int]] = {}
    for im in rec.images.values():
        i = index.get(im.name)
        if i is not None:
            for p in im.points2D:
                if p.has_point3D():
                    seen_by.setdefault(p.point3D_id, []).append(i)
    shared = np.zeros((len(names), len(names)), np.int32)
    for views in seen_by.values():
        views = np.unique(views)
        shared[np.ix_(views, views)] += 1
    out = []
    for i in range(len(names)):
        ok = [j for j in range(len(names)) if j != i and shared[i, j] > 0
              and motion.pairs_with(stations[i], stations[j], depth[i])]
        out.append(sorted(ok, key=lambda j: (-shared[i, j], abs(j - i)))[:count])
    return out


def _agreeing_left_depth(right: np.ndarray, left: np.ndarray, focal: float, baseline: float,
                         config: ReconstructConfig) -> np.ndarray:
    """The right image's depth map with the left one's depth wherever the left image sees the same point (within
    `motion_gate` σ of the rig's depth): both rectified cameras share their orientation, so a point has the same
    depth in both, and the left's is the finer (motion stereo). What only the right image sees keeps the rig's."""
    v, u = np.nonzero(right)
    z = right[v, u]
    column = np.rint(u + focal * baseline / z).astype(int)
    inside = column < left.shape[1]
    same_point = np.zeros_like(z)
    same_point[inside] = left[v[inside], column[inside]]
    gate = config.motion_gate * _depth_sigma(z, baseline, focal, config)
    agree = (same_point > 0) & (np.abs(same_point - z) < gate)
    out = right.copy()
    out[v[agree], u[agree]] = same_point[agree]
    return out


def canonical_order(mesh: o3d.geometry.TriangleMesh) -> o3d.geometry.TriangleMesh:
    """The same mesh with its vertices sorted by position and its triangles by vertex index. Marching cubes lists
    them in the order of the TSDF's hash map, which its threads fill differently from run to run; decimation is
    greedy in that order, so without this the same depth maps would give different models."""
    vertices = np.asarray(mesh.vertices)
    order = np.lexsort(vertices.T[::-1])
    triangles = np.argsort(order)[np.asarray(mesh.triangles)]  # each vertex's index in the sorted list
    # each triangle rotated to start at its smallest index, which keeps its winding
    first = np.argmin(triangles, axis=1)[:, None]
    triangles = np.take_along_axis(triangles, (first + np.arange(3)) % 3, axis=1)
    triangles = triangles[np.lexsort(triangles.T[::-1])]
    out = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(vertices[order]), o3d.utility.Vector3iVector(triangles))
    if mesh.has_vertex_colors():  # the TSDF's interpolated colours overshoot [0, 1] a little at sharp edges
        out.vertex_colors = o3d.utility.Vector3dVector(np.clip(np.asarray(mesh.vertex_colors)[order], 0.0, 1.0))
    return out


class FrameDepths:
    """Each registered frame's depth maps to fuse: per frame, by SGBM against its neighbour frames
    (`choose_neighbours`: shared SfM points, triangulation angle, viewing direction) and, for a rig, its own pair. A
    rig's left depth combines its own pair's with the neighbours' (`combine_depths`), and its right map takes the
    left's depth where both see a point; a single camera's depth is kept only where two neighbours agree (geometric
    consistency). A frame's maps depend only on its poses relative to its neighbours'. world_align (4 × 4) maps the
    model into the output frame."""

    def __init__(self, images: ImageSet, sparse: SparseModel, config: ReconstructConfig, world_align=None) -> None:
        self.config = config
        self.rig = rig = images.stereo and images.right_from_left is not None and images.right is not None
        self.cal = images.left if images.left is not None else calibration_of_camera(next(iter(sparse.reconstruction.cameras.values())))
        self.rect = Rectifier.from_calibrations(images.left, images.right, images.right_from_left) if rig else None
        self.K = self.rect.K if rig else self.cal.K
        align = np.eye(4) if world_align is None else world_align
        self.names = [n for n in images.names if n in sparse.world_from_left]
        self.cameras = [align @ sparse.world_from_left[n] for n in self.names]  # world ← left camera
        self.depths = view_depths(sparse, self.names, self.cameras)
        # world ← pinhole left camera
        self.stations = [camera @ self.rect.left_from_rect for camera in self.cameras] if rig else self.cameras
        self.motion = MotionDepth(self.K, self.cal.width, self.cal.height,
                                  config if rig else replace(config, sgbm_uniqueness=config.sgbm_uniqueness_checked))
        self.median = [float(np.median(d)) if len(d) else config.max_depth for d in self.depths]
        self.min_agree = 1 if rig else CHECKED_AGREE  # the estimates each pixel of a frame's maps rests on at least
        count = config.dense_neighbors if rig else 2 * config.dense_neighbors  # as many depth estimates per view
        self.neighbours = choose_neighbours(sparse, self.names, self.stations, self.median, self.motion, count) \
            if config.motion_stereo or not rig else [[]] * len(self.names)
        self.pair = PairDepth(self.rect, config) if rig else None
        self.workers = os.cpu_count() or 1
        self.frames = _Frames(images, self.rect, None if rig else undistortion_maps(self.cal),
                              keep=2 * count + 1 + 3 * self.workers)

    def views_of(self, i: int) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """Frame i's depth maps to fuse: [(depth, image, world ← view camera)], the left (pinhole) view first."""
        rig, pair, motion, focal, config = self.rig, self.pair, self.motion, self.K[0, 0], self.config
        images_i = self.frames.frame(self.names[i])
        pose = self.stations[i]
        estimates, others = [], []
        if rig:
            (depth, _, _), *others = pair.views(*images_i)
            estimates.append((depth, self.rect.baseline))
            nearest = max(focal * self.rect.baseline / pair.disparities,
                          NEAR_MARGIN * float(np.percentile(depth[depth > 0], 1))) \
                if (depth > 0).sum() >= MIN_DEPTH_PIXELS else None
        else:
            nearest = NEAR_MARGIN * float(np.percentile(self.depths[i], 1)) if len(self.depths[i]) else None
        if nearest is not None:
            for j in self.neighbours[i]:
                views = self.frames.frame(self.names[j])
                sources = [(views[0], self.stations[j])]  # its left image pairs with this one (choose_neighbours)
                if rig and motion.pairs_with(pose, self.stations[j] @ pair.left_from_right, self.median[i]):
                    sources.append((views[1], self.stations[j] @ pair.left_from_right))
                for image, world_from_view in sources:
                    fine = motion.depth((images_i[0], pose), (image, world_from_view), nearest)
                    if fine is not None:
                        estimates.append((fine, float(np.linalg.norm(world_from_view[:3, 3] - pose[:3, 3]))))
        if not estimates:
            return []
        depth = combine_depths(estimates, focal, config, min_agree=self.min_agree)
        others = [(_agreeing_left_depth(d, depth, focal, self.rect.baseline, config), img, rect_from_view)
                  for d, img, rect_from_view in others] if len(estimates) > 1 else others
        return [(depth, images_i[0], pose)] + [(d, image, pose @ rect_from_view) for d, image, rect_from_view in others]

    def each(self, consume, description: str) -> None:
        """consume(i, views_of(i)) for every frame in frame order, as one thread would; the depth maps are computed
        on every core (OpenCV releases the GIL), at most two frames per worker in flight."""
        with progress(description, total=len(self.names)) as advance, ThreadPoolExecutor(self.workers) as pool:
            pending: deque = deque()
            for i in range(len(self.names)):
                pending.append((i, pool.submit(self.views_of, i)))
                if len(pending) > 2 * self.workers:
                    j, views = pending.popleft()
                    consume(j, views.result())
                    advance(1)
            while pending:
                j, views = pending.popleft()
                consume(j, views.result())
                advance(1)


def fuse(images: ImageSet, sparse: SparseModel, config: ReconstructConfig, world_align=None) -> o3d.geometry.TriangleMesh:
    """Dense model of any registered image set: each frame's depth maps (`FrameDepths`) fused in a TSDF out to the
    fusion range, the mesh cropped to what the left images see within max_depth."""
    depths = FrameDepths(images, sparse, config, world_align)
    device = o3d.core.Device("CPU:0")
    vbg = o3d.t.geometry.VoxelBlockGrid(attr_names=("tsdf", "weight", "color"), attr_dtypes=(o3d.core.float32,) * 3,
                                        attr_channels=((1), (1), (3)), voxel_size=config.voxel, block_resolution=16,
                                        block_count=50000, device=device)
    intrinsic = o3d.core.Tensor(depths.K, o3d.core.float64)
    trunc = config.tsdf_truncation

    def integrate(depth: np.ndarray, image: np.ndarray, world_from_view: np.ndarray) -> None:
        if (depth > 0).sum() < MIN_DEPTH_PIXELS:
            return
        extrinsic = o3d.core.Tensor(np.linalg.inv(world_from_view), o3d.core.float64)
        d_img = o3d.t.geometry.Image(o3d.core.Tensor(depth))
        c_img = o3d.t.geometry.Image(o3d.core.Tensor(cv2.cvtColor(image, cv2.COLOR_BGR2RGB).astype(np.float32) / 255.0))
        blocks = vbg.compute_unique_block_coordinates(d_img, intrinsic, extrinsic, 1.0, config.fusion_range,
                                                      trunc_voxel_multiplier=trunc)
        if blocks.shape[0] == 0:  # no voxel block in reach of its depths: nothing to fuse (Open3D would raise)
            return
        vbg.integrate(blocks, d_img, c_img, intrinsic, intrinsic, extrinsic, 1.0, config.fusion_range,
                      trunc_voxel_multiplier=trunc)

    depths.each(lambda _, views: [integrate(*view) for view in views], "dense depth and fusion")
    # the frames a surface needs, each fusing one map (a rig's right one too) whose pixels rest on min_agree estimates
    frames = -(-config.tsdf_min_estimates // depths.min_agree)
    maps_per_frame = 2 if depths.rig and config.right_depth else 1
    # Open3D meshes the voxels whose weight (maps fused) exceeds the threshold: half a map under the count needed
    threshold = frames * maps_per_frame - 0.5
    if vbg.hashmap().size() == 0:
        raise ReconstructionError("no depth map could be fused", hint="check the images' overlap and calibration")
    mesh = canonical_order(vbg.extract_triangle_mesh(weight_threshold=threshold).to_legacy())
    seen = seen_within(np.asarray(mesh.vertices), mesh, depths.cameras, depths.cal, config.max_depth,
                       occlusion_tolerance=config.crop_occlusion_tolerance)
    mesh.remove_vertices_by_mask(~seen)
    return mesh
