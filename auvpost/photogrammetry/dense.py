"""Dense geometry on the CPU: OpenCV SGBM on the rectified stereo pairs → depth → Open3D TSDF (VoxelBlockGrid) →
marching cubes; or, for mono images, Poisson over the SfM points. Memory follows the TSDF volume, not the images."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import cv2
import numpy as np
import open3d as o3d

from auvpost.photogrammetry.config import ReconstructConfig
from auvpost.photogrammetry.images import ImageSet
from auvpost.photogrammetry.sfm import SparseModel
from auvpost.photogrammetry.visibility import seen_within
from auvpost.progress import progress
from auvpost.vision.stereo import Rectifier

MIN_DEPTH_PIXELS = 2000  # fewer valid depths: the pair adds nothing
NEAR_MARGIN = 0.8  # motion stereo searches down to this × the rig's nearest depth of the two stations


def _disparity(sgbm, left: np.ndarray, right: np.ndarray, pad: int) -> np.ndarray:
    """SGBM disparity (px) of a rectified pair. Both images are padded on the left by the disparity range first,
    so that the left band of the image, which SGBM leaves empty, gets the disparities its content has within the
    right image (black padding matches nothing)."""
    grow = lambda img: cv2.copyMakeBorder(img, 0, 0, pad, 0, cv2.BORDER_CONSTANT, value=0)  # noqa: E731
    return sgbm.compute(grow(left), grow(right))[:, pad:].astype(np.float32) / 16.0


def _sgbm(config: ReconstructConfig, min_disparity: int, disparities: int):
    b = config.sgbm_block
    mode = cv2.STEREO_SGBM_MODE_HH if config.sgbm_all_paths else cv2.STEREO_SGBM_MODE_SGBM_3WAY
    return cv2.StereoSGBM_create(minDisparity=min_disparity, numDisparities=disparities, blockSize=b,
                                 P1=int(config.sgbm_p1 * 3 * b ** 2), P2=int(config.sgbm_p2 * 3 * b ** 2),
                                 uniquenessRatio=10, speckleWindowSize=100, speckleRange=2, mode=mode)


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
        self.sgbm = _sgbm(config, 0, config.sgbm_disparities)
        self.range_per_depth = _range_per_depth(rect.K, rect.left_maps[0].shape)
        self.left_from_right = np.eye(4)
        self.left_from_right[0, 3] = rect.baseline  # the rectified right camera sits at +b along the rectified left x

    def _depth(self, disp: np.ndarray) -> np.ndarray:
        return _depth_from_disparity(disp, self.rect.K[0, 0] * self.rect.baseline, 0, self.range_per_depth,
                                     self.config.fusion_range)

    def views(self, left: np.ndarray, right: np.ndarray) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """[(depth, image, 4 × 4 rectified-left ← view camera)] of one rectified pair."""
        pad = self.config.sgbm_disparities
        out = [(self._depth(_disparity(self.sgbm, left, right, pad)), left, np.eye(4))]
        if self.config.right_depth:
            mirrored = _disparity(self.sgbm, cv2.flip(right, 1), cv2.flip(left, 1), pad)
            out.append((self._depth(cv2.flip(mirrored, 1)), right, self.left_from_right))
        return out


class MotionDepth:
    """Depth maps from one camera at two stations along the track (motion stereo): the rectified left images of
    consecutive frames, re-rectified about the baseline between their centres, matched by SGBM. The vehicle moves
    a few times the rig's baseline between frames, so a surface 3–5 m away gets a few times finer depth (depth σ
    ∝ z² / baseline) than from the rig alone."""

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

    def depths(self, first: tuple[np.ndarray, np.ndarray], second: tuple[np.ndarray, np.ndarray], nearest: float):
        """(depth of the first station, depth of the second), each in its own camera (K, the station's pose), from a
        pair of (rectified left image, world ← camera) stations and the nearest depth to search (m); None when they
        are too close, too far apart or look too differently for motion stereo."""
        (img_a, pose_a), (img_b, pose_b) = first, second
        cfg = self.config
        base = pose_b[:3, 3] - pose_a[:3, 3]
        b = float(np.linalg.norm(base))
        cos = float(pose_a[:3, 2] @ pose_b[:3, 2])
        if not (cfg.motion_min_baseline <= b <= cfg.motion_max_baseline) or cos < np.cos(np.deg2rad(cfg.motion_max_angle)):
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
        sgbm, pad = _sgbm(cfg, lo_d, num), lo_d + num
        rows, cols = np.indices(masks[0].shape)
        range_per_depth = _range_per_depth(K, masks[0].shape)

        def station_depth(disp: np.ndarray, k: int, sign: int) -> np.ndarray:
            """Station k's depth, where both the pixel and its match lie inside the warped images, resampled from the
            re-rectified camera into the station's own (same centre, so depth scales by the rays' z ratio)."""
            match = np.clip(np.rint(cols - sign * disp).astype(int), 0, size[0] - 1)
            depth = _depth_from_disparity(disp, f * b, lo_d, range_per_depth, cfg.fusion_range)
            depth[~(masks[k] & masks[1 - k][rows, match])] = 0.0
            ray = homographies[k] @ self.pixels
            shape = self.size[::-1]
            back = cv2.remap(depth, (ray[0] / ray[2]).reshape(shape).astype(np.float32),
                             (ray[1] / ray[2]).reshape(shape).astype(np.float32), cv2.INTER_NEAREST, borderValue=0)
            return (back / ray[2].reshape(shape)).astype(np.float32)

        mirrored = cv2.flip(_disparity(sgbm, cv2.flip(rect[1], 1), cv2.flip(rect[0], 1), pad), 1)
        return station_depth(_disparity(sgbm, rect[0], rect[1], pad), 0, 1), station_depth(mirrored, 1, -1)


@dataclass
class _Station:
    """One registered frame waiting for its motion-stereo depth from the frame after it."""

    left: np.ndarray  # rectified left image
    world_from_rect: np.ndarray
    rig: list  # PairDepth.views
    motion: list = field(default_factory=list)  # depth maps in the rectified left camera

    @cached_property
    def nearest(self) -> float:
        """m: the rig's nearest depth in view (1st percentile), infinite when it has too few; computed once, though
        each station is paired twice (with the frame before it and the one after)."""
        depth = self.rig[0][0]
        return float(np.percentile(depth[depth > 0], 1)) if (depth > 0).sum() >= MIN_DEPTH_PIXELS else np.inf

    def views(self) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """[(depth, image, 4 × 4 world ← view camera)]: the left depth is the motion-stereo depth where there is one
        (the mean of the two neighbours' where both have it) and the rig's elsewhere."""
        (depth, image, _), *others = self.rig
        if self.motion:
            stack = np.stack(self.motion)
            count = (stack > 0).sum(0)
            fine = np.where(count > 0, stack.sum(0) / np.maximum(count, 1), 0.0)
            depth = np.where(count > 0, fine, depth).astype(np.float32)
        return [(depth, image, self.world_from_rect)] + [(d, img, self.world_from_rect @ rect_from_view)
                                                         for d, img, rect_from_view in others]


def fuse_stereo(images: ImageSet, sparse: SparseModel, config: ReconstructConfig, world_align=None) -> o3d.geometry.TriangleMesh:
    """TSDF fusion of every registered pair's depth maps (refined by motion stereo with the neighbouring frames
    when `motion_stereo`) out to the fusion range, the mesh cropped to what the left images see within max_depth;
    world_align (4 × 4) maps the model into the output frame."""
    rect = Rectifier.from_calibrations(images.left, images.right, images.right_from_left)
    depths = PairDepth(rect, config)
    motion = MotionDepth(rect.K, images.left.width, images.left.height, config)
    rig_nearest = rect.K[0, 0] * rect.baseline / config.sgbm_disparities
    device = o3d.core.Device("CPU:0")
    vbg = o3d.t.geometry.VoxelBlockGrid(attr_names=("tsdf", "weight", "color"), attr_dtypes=(o3d.core.float32,) * 3,
                                        attr_channels=((1), (1), (3)), voxel_size=config.voxel, block_resolution=16,
                                        block_count=50000, device=device)
    intrinsic = o3d.core.Tensor(rect.K, o3d.core.float64)
    align = np.eye(4) if world_align is None else world_align
    names = [n for n in images.names if n in sparse.world_from_left]
    trunc = config.tsdf_truncation

    def integrate(station: _Station) -> None:
        for depth, image, world_from_view in station.views():
            if (depth > 0).sum() < MIN_DEPTH_PIXELS:
                continue
            extrinsic = o3d.core.Tensor(np.linalg.inv(world_from_view), o3d.core.float64)
            d_img = o3d.t.geometry.Image(o3d.core.Tensor(depth))
            c_img = o3d.t.geometry.Image(o3d.core.Tensor(cv2.cvtColor(image, cv2.COLOR_BGR2RGB).astype(np.float32) / 255.0))
            blocks = vbg.compute_unique_block_coordinates(d_img, intrinsic, extrinsic, 1.0, config.fusion_range,
                                                          trunc_voxel_multiplier=trunc)
            vbg.integrate(blocks, d_img, c_img, intrinsic, intrinsic, extrinsic, 1.0, config.fusion_range,
                          trunc_voxel_multiplier=trunc)

    pending = None
    with progress("fusing stereo depth", total=len(names)) as advance:
        for name in names:
            advance(1)
            left, right = rect.rectify(cv2.imread(str(images.root / "left" / name)),
                                       cv2.imread(str(images.root / "right" / name)))
            station = _Station(left, align @ sparse.world_from_left[name] @ rect.left_from_rect, depths.views(left, right))
            if pending is not None and config.motion_stereo:
                near = min(pending.nearest, station.nearest)
                nearest = max(rig_nearest, NEAR_MARGIN * near) if np.isfinite(near) else rig_nearest
                pair = motion.depths((pending.left, pending.world_from_rect), (left, station.world_from_rect), nearest)
                if pair is not None:
                    pending.motion.append(pair[0])
                    station.motion.append(pair[1])
            if pending is not None:
                integrate(pending)
            pending = station
        if pending is not None:
            integrate(pending)
    mesh = vbg.extract_triangle_mesh(weight_threshold=config.tsdf_weight_threshold).to_legacy()
    poses = [align @ sparse.world_from_left[n] for n in names]
    mesh.remove_vertices_by_mask(~seen_within(np.asarray(mesh.vertices), mesh, poses, images.left, config.max_depth))
    return mesh


def mesh_from_points(sparse: SparseModel, world_align=None) -> o3d.geometry.TriangleMesh:
    """Mono images: screened Poisson over the SfM points (coarse, but a model)."""
    pts = np.array([p.xyz for p in sparse.reconstruction.points3D.values()])
    cols = np.array([p.color for p in sparse.reconstruction.points3D.values()]) / 255.0
    if world_align is not None:
        pts = pts @ world_align[:3, :3].T + world_align[:3, 3]
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    pcd.colors = o3d.utility.Vector3dVector(cols)
    pcd.estimate_normals()
    pcd.orient_normals_consistent_tangent_plane(10)
    mesh, density = o3d.geometry.TriangleMesh.create_from_point_cloud_poisson(pcd, depth=8)
    density = np.asarray(density)
    mesh.remove_vertices_by_mask(density < np.quantile(density, 0.1))
    return mesh


def clean(mesh: o3d.geometry.TriangleMesh, target_triangles: int, box=None) -> o3d.geometry.TriangleMesh:
    """Crop, drop small pieces and degenerate faces, decimate to the target."""
    if box is not None:
        mesh = mesh.crop(o3d.geometry.AxisAlignedBoundingBox(*box))
    mesh.remove_degenerate_triangles()
    mesh.remove_duplicated_triangles()
    mesh.remove_duplicated_vertices()
    if len(mesh.triangles):
        clusters, counts, _ = mesh.cluster_connected_triangles()
        clusters, counts = np.asarray(clusters), np.asarray(counts)
        mesh.remove_triangles_by_mask(counts[clusters] < max(50, 0.01 * counts.max()))
        mesh.remove_unreferenced_vertices()
    if len(mesh.triangles) > target_triangles:
        mesh = mesh.simplify_quadric_decimation(target_triangles)
    mesh.remove_unreferenced_vertices()
    mesh.compute_vertex_normals()
    return mesh
