"""Configuration of `auvpost reconstruct` (section `reconstruct` of auvpost.yaml). Lengths m, times s."""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

from auvpost.errors import check_options


class Mapper(StrEnum):
    """How SfM poses the images."""

    NAVIGATION = "navigation"
    INCREMENTAL = "incremental"
    GLOBAL = "global"


class SgbmMode(StrEnum):
    """How SGBM aggregates its matching cost: along 8 paths in two passes (OpenCV's MODE_HH), 5 paths in one pass
    (MODE_SGBM), or the 3-way approximation (MODE_SGBM_3WAY)."""

    EIGHT_PATHS = "eight_paths"
    FIVE_PATHS = "five_paths"
    THREE_WAY = "three_way"


class DeliveryFrame(StrEnum):
    """Where the model is delivered: the map's (the navigation's world) or the referenced object's own frame."""

    MAP = "map"
    OBJECT = "object"


@dataclass
class ReconstructConfig:
    start: float | None = None  # s, header time: first image used (None: from the start)
    stop: float | None = None  # s: last image used
    object: str | None = None  # keep the images that see this object (id in objects.yaml or a map detection;
    # "detected": every object the map found) and crop the model to it
    frame: DeliveryFrame = DeliveryFrame.MAP  # object: the model in the frame of the object `reference` referenced
    # (this object, else the one in the most frames), placed through the referenced frames' CP fits
    region_margin: float = 1.0  # m around the object's box: an image that sees any of it within max_depth is kept,
    # and the model is cropped to it
    blur_ratio: float = 0.35  # drop an image whose sharpness (variance of the Laplacian) is below this × the median
    # of the 9 images around it in time
    empty_std: float = 4.0  # drop an image whose grey-level σ is below this (nothing in view)
    correct: bool = True  # grey-world + CLAHE for matching and texture
    clahe_clip: float = 2.0
    sift_max_features: int = 8192  # SIFT features kept per image (the strongest)
    sift_first_octave: int | None = None  # SIFT's first octave: -1 upsamples each image 2× first (COLMAP's default,
    # the most small features), 0 works at the image's own size (about 3× faster extraction); None: -1 for images
    # whose longer side is under sift_upsample_below px, else 0
    sift_upsample_below: int = 1000  # px: a 1280-px image at its own size already resolves what a 640-px one
    # upsampled does (tuned on the 1280 × 960 rig of benchmarks/accuracy.py and the 1280 × 720 folder of
    # bench_folder.py; the 640 × 480 dives keep COLMAP's default)
    mapper: Mapper = Mapper.NAVIGATION  # navigation: a calibrated rig logged with its navigation poses starts from
    # them (the frames that see the same surfaces matched, points triangulated, then a bundle adjustment; anything
    # else maps incrementally); incremental (COLMAP) or global (GLOMAP: rotation averaging, then global positioning)
    view_overlap: float = 0.3  # navigation: two frames are matched when this share of the points one frame's rig
    # triangulates falls in the other's image (at their navigation poses)
    view_neighbors: int = 10  # navigation: the frames of most overlap matched with each frame (at most)
    sequential_overlap: int = 10  # images matched with each of the next ones in time
    spatial_neighbors: int = 20  # images matched by navigation proximity (0: no spatial matching)
    spatial_max_distance: float = 6.0  # m between camera priors for spatial matching
    prior_sigma: float = 0.5  # m, σ of the navigation position priors
    max_depth: float = 5.0  # m: the model covers the surfaces an image sees within this range (along its ray)
    depth_margin: float = 0.5  # m: stereo depth is fused this much further, so that surfaces near the edge of the
    # range get the observations the TSDF needs; the mesh is then cropped to what the images see within max_depth
    crop_occlusion_tolerance: float = 0.03  # m: in that crop, a ray that hits the mesh this close before a vertex
    # still sees it (the fused surface is rough by 1–3 cm at 4–5 m, and would otherwise hide its own far vertices)
    voxel: float = 0.02  # m, TSDF voxel edge
    tsdf_truncation: float = 5.0  # voxels: the TSDF band each side of a depth (wider bands merge thin parts)
    tsdf_min_estimates: int = 2  # independent depth estimates a surface needs to be meshed. A rig's frame gives one
    # (its left and right maps share the pair's matching), so a surface needs two frames' maps; a single camera's
    # map is kept only where two views agree, so one frame's map already holds two
    right_depth: bool = True  # fuse the right image's depth map too (sees past the left one's occlusions)
    min_depth: float = 1.45  # m: the nearest surface the stereo matching searches (tuned, sample dive alone); the
    # rig's SGBM searches f·b / min_depth disparities, rounded up to 16 (64 on the sample's 640 × 480, 0.2 m rig;
    # a fixed 64 left a 1280 × 960, 0.3 m rig nothing nearer than 4.3 m), and motion stereo as near
    sgbm_block: int = 5
    sgbm_p1: float = 4.0  # SGBM smoothness penalties, × 3 channels × block²: a ±1 px disparity change between
    sgbm_p2: float = 24.0  # neighbours, and any larger one (OpenCV's usual 8 and 32 flatten the textured surfaces)
    sgbm_uniqueness: int = 25  # %: a disparity is kept only where its cost beats every other (beyond ±1 px) by
    # this margin; the far, faint surfaces' ambiguous matches are dropped rather than fused (OpenCV's usual 10)
    sgbm_uniqueness_checked: int = 0  # %: the margin of a single camera's matches, which another view must
    # confirm (`combine_depths`): that check, not the margin, rejects the ambiguous ones. Tuned on two mono dives
    # (manifold seeds 5 and 8): F@2cm 25 % 0.51, 10 % 0.58 on seed 5; 10 → 0 % 0.631 → 0.657 (seed 5) and
    # 0.609 → 0.632 (seed 8)
    sgbm_mode: SgbmMode = SgbmMode.EIGHT_PATHS  # SGBM's cost aggregation
    tie_groups: bool = True  # frames SfM left in groups with no point in common are moved onto the others by ICP of
    # their dense depth (groups.py): without it a group keeps the navigation's placement relative to the rest
    motion_stereo: bool = True  # a rig: refine each left depth map by SGBM with its neighbour frames' images
    # (longer baselines than the rig's: finer depth on the far surfaces); a single camera always uses them
    dense_neighbors: int = 2  # neighbour frames whose images are matched with each left image (a rig's: both of
    # its images; a single camera's: twice as many frames, for as many depth estimates per view), chosen by the SfM
    # points they share (on the sample, the frames before and after along the pass: 0.6 m away, ± the rig's 0.2 m)
    dense_min_angle: float = 5.0  # deg: the triangulation angle of a neighbour at the view's median depth (the
    # sample's 0.3 m at 3.5 m): a smaller one adds little to the rig's baseline
    dense_max_angle: float = 25.0  # deg (1.5 m at 3.5 m): a larger one, and the views differ too much for block matching
    motion_max_angle: float = 15.0  # deg between the two optical axes
    motion_max_extent: float = 2.5  # × the image size: a pair whose re-rectified images grow larger is skipped
    # (tuned on the held-out mono dive: 1.5 left out the pairs 1.2 m apart, F@2cm 0.58 against 0.63; the rig's
    # sample window is the same either way)
    motion_gate: float = 4.0  # two depth estimates of a pixel agree within this × the σ of their difference:
    # 3 × the RMS of SGBM's disparity errors, that RMS being about 4/3 of their robust σ (held-out manifold_31
    # against the true depth: robust σ 0.26-0.30 px, RMS within 2 px 0.35-0.44 px). F@2cm 3 → 4 σ, the dense step
    # replayed on saved inputs: manifold_31 0.790 → 0.792, murky_34 0.752 → 0.754, mono seed 5 0.658 → 0.667, the
    # sample 0.8110 → 0.8115 (5 σ: 0.788 and 0.753); whole runs in docs/accuracy.md, within their spread at 2 cm
    sgbm_sigma_disparity: float = 0.3  # px, robust σ of SGBM's disparity (1.4826 × MAD; the sample's images, and
    # 0.26-0.30 px on held-out manifold_31): it weighs the estimates and sets the gate's σ
    target_triangles: int = 150000  # decimation
    texture_size: int = 2048  # px, square texture atlas
    crop_to_object: bool = True  # with `object`, keep the mesh within the object's box (+ region_margin)

    def __post_init__(self) -> None:
        check_options(self, positive=("region_margin", "clahe_clip", "sift_max_features", "sift_upsample_below", "sequential_overlap", "spatial_max_distance", "view_neighbors",
                                       "prior_sigma", "max_depth", "voxel", "tsdf_truncation", "tsdf_min_estimates",
                                       "min_depth", "sgbm_block", "motion_gate", "sgbm_sigma_disparity",
                                       "target_triangles", "texture_size"),
                      non_negative=("start", "stop", "blur_ratio", "empty_std", "spatial_neighbors", "depth_margin",
                                    "crop_occlusion_tolerance", "sgbm_p1", "sgbm_p2", "sgbm_uniqueness", "sgbm_uniqueness_checked",
                                    "dense_neighbors", "dense_min_angle", "dense_max_angle", "motion_max_angle",
                                    "motion_max_extent"), probability=("view_overlap",))

    @property
    def fusion_range(self) -> float:
        """m: the range along each viewing ray of the stereo depth fused."""
        return self.max_depth + self.depth_margin
