"""Sparse stereo on a calibrated rig: rectification, Harris corners with sub-pixel refinement, matching along the
epipolar line by normalised cross-correlation with a left–right consistency check, and triangulation with each
point's covariance from the stereo error model (ALGORITHMS.md §4: σ_z ≈ z² / (f b) · σ_d)."""

from __future__ import annotations

from dataclasses import dataclass, replace

import cv2
import numba
import numpy as np
from scipy import ndimage

from auvpost.io.records import CameraCalibration
from auvpost.vision.settings import StereoSettings

SUBPIX_CRITERIA = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 30, 0.01)


@dataclass(frozen=True)
class Rectifier:
    """Undistort-and-rectify maps of a stereo rig, the rectified left camera's K, its rotation from the left
    camera (p_rect = rect_from_left · p_left) and the baseline (m)."""

    left_maps: tuple[np.ndarray, np.ndarray]
    right_maps: tuple[np.ndarray, np.ndarray]
    K: np.ndarray
    rect_from_left: np.ndarray
    baseline: float

    @classmethod
    def from_calibrations(cls, left: CameraCalibration, right: CameraCalibration,
                          right_from_left: np.ndarray | None = None) -> Rectifier:
        """From the CameraInfos' R and P (a ROS stereo pair) or, when P carries no baseline (a folder's
        calibration), from cv2.stereoRectify on the rig transform."""
        size = (left.width, left.height)
        if np.isclose(right.P[0, 3], 0.0):
            if right_from_left is None:
                raise ValueError("the calibration gives no baseline and no right_from_left transform")
            r1, r2, p1, p2, *_ = cv2.stereoRectify(left.K, left.D, right.K, right.D, size, right_from_left[:3, :3],
                                                   right_from_left[:3, 3].reshape(3, 1), alpha=0)
        else:
            r1, r2, p1, p2 = left.R, right.R, left.P, right.P
        maps = (cv2.initUndistortRectifyMap(left.K, left.D, r1, p1[:3, :3], size, cv2.CV_32FC1),
                cv2.initUndistortRectifyMap(right.K, right.D, r2, p2[:3, :3], size, cv2.CV_32FC1))
        return cls(maps[0], maps[1], np.asarray(p1[:3, :3], float), np.asarray(r1, float), float(-p2[0, 3] / p2[0, 0]))

    @property
    def left_from_rect(self) -> np.ndarray:
        """4 × 4: left camera ← rectified left camera (a pure rotation)."""
        out = np.eye(4)
        out[:3, :3] = self.rect_from_left.T
        return out

    def rectify(self, left: np.ndarray, right: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return (cv2.remap(left, *self.left_maps, cv2.INTER_LINEAR), cv2.remap(right, *self.right_maps, cv2.INTER_LINEAR))


@dataclass(frozen=True)
class StereoCloud:
    """Triangulated corners in the rectified left camera frame (x right, y down, z forward), m."""

    points: np.ndarray  # (M, 3)
    cov: np.ndarray  # (M, 3, 3)
    left_px: np.ndarray  # (M, 2) rectified left pixel
    disparity: np.ndarray  # (M,)
    image: np.ndarray | None = None  # the rectified left image (grey), for the points' appearance
    K: np.ndarray | None = None  # its camera matrix

    def patches(self, index: np.ndarray, turn: float, s: StereoSettings) -> np.ndarray:
        """(len(index), patch_size²): the points' appearance, zero-mean and unit-norm (NCC = dot product): the image
        around each over patch_radius on the object (a fixed size whatever the range or resolution), its grid turned
        by `turn` (rad, in the image plane) so that views at other headings compare."""
        spacing = s.patch_radius * self.K[0, 0] / self.points[index, 2] / ((s.patch_size - 1) / 2)
        return metric_patches(self.image, self.left_px[index], spacing, turn, s.patch_size)


def _grey(img: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(img, cv2.COLOR_BGR2GRAY) if img.ndim == 3 else img


def harris_corners(grey: np.ndarray, s: StereoSettings) -> np.ndarray:
    """(K, 2) sub-pixel Harris corners: local maxima of the response above a floor and above a share of the
    strongest response around them, strongest first."""
    response = cv2.cornerHarris(grey.astype(np.float32) / 255.0, s.harris_block, 3, s.harris_k)
    peak = response == ndimage.maximum_filter(response, 5)
    local = ndimage.maximum_filter(response, s.corner_tile)
    peaks = response[peak & (response > 0)]
    floor = s.corner_floor_over_median * float(np.median(peaks)) if peaks.size else np.inf
    keep = peak & (response > floor) & (response > s.corner_relative * local)
    margin = s.ncc_window  # corners whose correlation window leaves the image cannot be matched
    keep[:margin], keep[-margin:], keep[:, :margin], keep[:, -margin:] = False, False, False, False
    v, u = np.nonzero(keep)
    order = np.argsort(-response[v, u], kind="stable")[: int(round(s.corners_per_megapixel * grey.size / 1e6))]
    pts = np.column_stack([u[order], v[order]]).astype(np.float32).reshape(-1, 1, 2)
    if len(pts):
        cv2.cornerSubPix(grey, pts, (s.subpix_window, s.subpix_window), (-1, -1), SUBPIX_CRITERIA)
    return pts.reshape(-1, 2).astype(float)


@numba.njit(cache=True)
def _ncc_row(a, b, ua, va, ub_lo, ub_hi, half):
    """NCC of the window of `a` at (ua, va) with the windows of `b` on row va at columns ub_lo..ub_hi."""
    n = ub_hi - ub_lo + 1
    out = np.full(n, -1.0)
    size = (2 * half + 1) ** 2
    sa = 0.0
    saa = 0.0
    for dv in range(-half, half + 1):
        for du in range(-half, half + 1):
            x = a[va + dv, ua + du]
            sa += x
            saa += x * x
    ma = sa / size
    va_ = saa / size - ma * ma
    if va_ <= 1e-6:
        return out
    for k in range(n):
        ub = ub_lo + k
        sb = 0.0
        sbb = 0.0
        sab = 0.0
        for dv in range(-half, half + 1):
            for du in range(-half, half + 1):
                x = a[va + dv, ua + du]
                y = b[va + dv, ub + du]
                sb += y
                sbb += y * y
                sab += x * y
        mb = sb / size
        vb = sbb / size - mb * mb
        if vb > 1e-6:
            out[k] = (sab / size - ma * mb) / np.sqrt(va_ * vb)
    return out


@numba.njit(cache=True)
def _match(left, right, corners, half, d_lo, d_hi, min_ncc, uniqueness, lr_tol):
    """Integer disparity of each left corner (−1 where it fails): best NCC along the row, unique, and the best
    left match of the right window coming back to the corner."""
    h, w = left.shape
    out = np.full(corners.shape[0], -1.0)
    for c in range(corners.shape[0]):
        ul = int(np.rint(corners[c, 0]))
        vl = int(np.rint(corners[c, 1]))
        if vl - half < 0 or vl + half >= h or ul - half < 0 or ul + half >= w:
            continue
        lo = max(ul - d_hi, half)
        hi = ul - d_lo
        if hi < lo:
            continue
        scores = _ncc_row(left, right, ul, vl, lo, hi, half)
        k = int(np.argmax(scores))
        best = scores[k]
        if best < min_ncc:
            continue
        second = -1.0
        for j in range(scores.shape[0]):
            if abs(j - k) > 2 and scores[j] > second:
                second = scores[j]
        if second >= uniqueness * best:
            continue
        ur = lo + k
        back_lo = ur + d_lo
        back_hi = min(ur + d_hi, w - 1 - half)
        if back_hi < back_lo:
            continue
        back = _ncc_row(right, left, ur, vl, back_lo, back_hi, half)
        if abs(back_lo + int(np.argmax(back)) - ul) > lr_tol:
            continue
        out[c] = ul - ur
    return out


def match_corners(left: np.ndarray, right: np.ndarray, s: StereoSettings, max_disparity: float
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Rectified grey images → (left corners (K, 2), right positions (K, 2)) of the matched corners, searched up to
    max_disparity px; each right position is refined on the right image's own corner, so a corner on an occluding
    edge keeps its geometry."""
    left, right = _grey(left), _grey(right)
    corners = harris_corners(left, s)
    if len(corners) == 0:
        return np.zeros((0, 2)), np.zeros((0, 2))
    disp = _match(left.astype(np.float64), right.astype(np.float64), corners, s.ncc_window // 2,
                  int(np.floor(s.min_disparity)), int(np.ceil(max_disparity)), s.min_ncc, s.uniqueness, s.lr_tolerance)
    ok = disp > 0
    corners = corners[ok]
    guess = corners - np.column_stack([disp[ok], np.zeros(ok.sum())])
    refined = guess.astype(np.float32).reshape(-1, 1, 2).copy()
    if len(refined):
        cv2.cornerSubPix(right, refined, (s.subpix_window, s.subpix_window), (-1, -1), SUBPIX_CRITERIA)
    refined = refined.reshape(-1, 2).astype(float)
    good = (np.abs(refined[:, 1] - corners[:, 1]) <= s.row_tolerance) & (np.linalg.norm(refined - guess, axis=1) <= 1.5)
    d = corners[:, 0] - refined[:, 0]
    good &= (d >= s.min_disparity) & (d <= max_disparity)
    return corners[good], refined[good]


def triangulate(left_px: np.ndarray, right_px: np.ndarray, K: np.ndarray, baseline: float, sigma_px: float,
                sigma_disparity: float) -> StereoCloud:
    """Rectified correspondences → points in the rectified left frame, with covariances J Σ Jᵀ propagated from
    independent errors of the left corner's position (σ_px on u and v) and of the disparity (σ_disparity)."""
    f, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    u, v = left_px[:, 0], left_px[:, 1]
    d = u - right_px[:, 0]
    z = f * baseline / d
    x = (u - cx) * baseline / d
    y = (v - cy) * baseline / d * f / fy
    # Jacobian of (x, y, z) in (u, v, d), scaled by each input's σ
    n = len(d)
    jac = np.zeros((n, 3, 3))
    jac[:, 0, 0] = baseline / d * sigma_px
    jac[:, 1, 1] = baseline / d * f / fy * sigma_px
    jac[:, 0, 2] = -x / d * sigma_disparity
    jac[:, 1, 2] = -y / d * sigma_disparity
    jac[:, 2, 2] = -z / d * sigma_disparity
    cov = np.einsum("nij,nkj->nik", jac, jac)
    return StereoCloud(np.column_stack([x, y, z]), cov, left_px, d)


def stereo_cloud(left: np.ndarray, right: np.ndarray, rectifier: Rectifier, s: StereoSettings) -> StereoCloud:
    """A raw stereo pair → its triangulated corner cloud in the rectified left frame, with each point's appearance."""
    rl, rr = rectifier.rectify(_grey(left), _grey(right))
    lp, rp = match_corners(rl, rr, s, rectifier.K[0, 0] * rectifier.baseline / s.min_range)
    cloud = triangulate(lp, rp, rectifier.K, rectifier.baseline, s.sigma_px, s.sigma_disparity)
    return replace(cloud, image=rl, K=rectifier.K)


def metric_patches(grey: np.ndarray, px: np.ndarray, spacing: np.ndarray, turn: float, size: int) -> np.ndarray:
    """(M, size²): the image on a size × size grid around each pixel, its cells spacing[m] px apart and its axes
    turned by `turn` (rad), zero-mean and unit-norm. The image is smoothed to the typical cell first so that a
    coarse grid does not alias."""
    if not len(px):
        return np.zeros((0, size * size), np.float32)
    img = grey.astype(np.float32)
    if np.median(spacing) > 1.0:
        img = cv2.GaussianBlur(img, (0, 0), 0.5 * float(np.median(spacing)))
    g = np.arange(size) - (size - 1) / 2
    gx, gy = np.meshgrid(g, g)
    c, sn = np.cos(turn), np.sin(turn)
    mx = (px[:, 0, None, None] + spacing[:, None, None] * (c * gx - sn * gy)).astype(np.float32)
    my = (px[:, 1, None, None] + spacing[:, None, None] * (sn * gx + c * gy)).astype(np.float32)
    vals = cv2.remap(img, np.ascontiguousarray(mx.reshape(-1, size)), np.ascontiguousarray(my.reshape(-1, size)),
                     cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE).reshape(len(px), size * size)
    vals -= vals.mean(axis=1, keepdims=True)
    return vals / np.maximum(np.linalg.norm(vals, axis=1, keepdims=True), 1e-6)
