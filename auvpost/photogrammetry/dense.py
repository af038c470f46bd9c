"""Dense geometry on the CPU: OpenCV SGBM on the rectified stereo pairs → depth → Open3D TSDF (VoxelBlockGrid) →
marching cubes; or, for mono images, Poisson over the SfM points. Memory follows the TSDF volume, not the images."""

from __future__ import annotations

import cv2
import numpy as np
import open3d as o3d

from auvpost.photogrammetry.config import ReconstructConfig
from auvpost.photogrammetry.images import ImageSet
from auvpost.photogrammetry.sfm import SparseModel
from auvpost.progress import progress
from auvpost.vision.stereo import Rectifier

MIN_DEPTH_PIXELS = 2000  # fewer valid depths: the pair adds nothing


def _disparity(sgbm, left: np.ndarray, right: np.ndarray, pad: int) -> np.ndarray:
    """SGBM disparity (px) of a rectified pair. Both images are padded on the left by the disparity range first,
    so that the left band of the image, which SGBM leaves empty, gets the disparities its content has within the
    right image (black padding matches nothing)."""
    grow = lambda img: cv2.copyMakeBorder(img, 0, 0, pad, 0, cv2.BORDER_CONSTANT, value=0)  # noqa: E731
    return sgbm.compute(grow(left), grow(right))[:, pad:].astype(np.float32) / 16.0


class PairDepth:
    """Depth maps of rectified stereo pairs: SGBM, depth = f·b / disparity where the range along the pixel's ray is
    within max_depth. With `right_depth`, each pair also gives the right image's depth map (SGBM on the mirrored
    pair): the right camera sees past the left one's occlusions, which are the vertical faces seen from above."""

    def __init__(self, rect: Rectifier, width: int, height: int, config: ReconstructConfig) -> None:
        self.rect, self.config = rect, config
        b = config.sgbm_block
        mode = cv2.STEREO_SGBM_MODE_HH if config.sgbm_all_paths else cv2.STEREO_SGBM_MODE_SGBM_3WAY
        self.sgbm = cv2.StereoSGBM_create(minDisparity=0, numDisparities=config.sgbm_disparities, blockSize=b,
                                          P1=int(config.sgbm_p1 * 3 * b ** 2), P2=int(config.sgbm_p2 * 3 * b ** 2),
                                          uniquenessRatio=10, speckleWindowSize=100, speckleRange=2, mode=mode)
        k = rect.K
        u, v = np.meshgrid(np.arange(width), np.arange(height))
        self.range_per_depth = np.sqrt(((u - k[0, 2]) / k[0, 0]) ** 2 + ((v - k[1, 2]) / k[1, 1]) ** 2 + 1.0)
        self.left_from_right = np.eye(4)
        self.left_from_right[0, 3] = rect.baseline  # the rectified right camera sits at +b along the rectified left x

    def _depth(self, disp: np.ndarray) -> np.ndarray:
        depth = np.where(disp > 1.0, self.rect.K[0, 0] * self.rect.baseline / np.maximum(disp, 1e-6), 0.0)
        depth[depth * self.range_per_depth > self.config.max_depth] = 0.0
        return depth.astype(np.float32)

    def views(self, left: np.ndarray, right: np.ndarray) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """[(depth, image, 4 × 4 rectified-left ← view camera)] of one rectified pair."""
        pad = self.config.sgbm_disparities
        out = [(self._depth(_disparity(self.sgbm, left, right, pad)), left, np.eye(4))]
        if self.config.right_depth:
            mirrored = _disparity(self.sgbm, cv2.flip(right, 1), cv2.flip(left, 1), pad)
            out.append((self._depth(cv2.flip(mirrored, 1)), right, self.left_from_right))
        return out


def fuse_stereo(images: ImageSet, sparse: SparseModel, config: ReconstructConfig, world_align=None) -> o3d.geometry.TriangleMesh:
    """TSDF fusion of every registered pair's depth maps; world_align (4 × 4) maps the model into the output frame."""
    rect = Rectifier.from_calibrations(images.left, images.right, images.right_from_left)
    depths = PairDepth(rect, images.left.width, images.left.height, config)
    device = o3d.core.Device("CPU:0")
    vbg = o3d.t.geometry.VoxelBlockGrid(attr_names=("tsdf", "weight", "color"), attr_dtypes=(o3d.core.float32,) * 3,
                                        attr_channels=((1), (1), (3)), voxel_size=config.voxel, block_resolution=16,
                                        block_count=50000, device=device)
    intrinsic = o3d.core.Tensor(rect.K, o3d.core.float64)
    align = np.eye(4) if world_align is None else world_align
    names = [n for n in images.names if n in sparse.world_from_left]
    trunc, left_from_rect = config.tsdf_truncation, rect.left_from_rect
    with progress("fusing stereo depth", total=len(names)) as advance:
        for name in names:
            advance(1)
            left, right = rect.rectify(cv2.imread(str(images.root / "left" / name)),
                                       cv2.imread(str(images.root / "right" / name)))
            world_from_rect = align @ sparse.world_from_left[name] @ left_from_rect
            for depth, image, rect_from_view in depths.views(left, right):
                if (depth > 0).sum() < MIN_DEPTH_PIXELS:
                    continue
                extrinsic = o3d.core.Tensor(np.linalg.inv(world_from_rect @ rect_from_view), o3d.core.float64)
                d_img = o3d.t.geometry.Image(o3d.core.Tensor(depth))
                c_img = o3d.t.geometry.Image(o3d.core.Tensor(cv2.cvtColor(image, cv2.COLOR_BGR2RGB).astype(np.float32) / 255.0))
                blocks = vbg.compute_unique_block_coordinates(d_img, intrinsic, extrinsic, 1.0, config.max_depth,
                                                              trunc_voxel_multiplier=trunc)
                vbg.integrate(blocks, d_img, c_img, intrinsic, intrinsic, extrinsic, 1.0, config.max_depth,
                              trunc_voxel_multiplier=trunc)
    return vbg.extract_triangle_mesh(weight_threshold=config.tsdf_weight_threshold).to_legacy()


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
