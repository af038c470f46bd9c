"""Rigid-body helpers shared by every subpackage. Quaternions are (x, y, z, w), as ROS and SciPy write them."""

from __future__ import annotations

import numpy as np

# ENU ← NED swaps x/y and flips z; FLU ← FRD flips y and z. Both are their own inverse.
R_ENU_NED = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
R_FLU_FRD = np.diag([1.0, -1.0, -1.0])


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """(…, 4) quaternions → (…, 3, 3) rotation matrices."""
    q = np.asarray(q, dtype=float)
    x, y, z, w = np.moveaxis(q / np.linalg.norm(q, axis=-1, keepdims=True), -1, 0)
    m = np.empty(q.shape[:-1] + (3, 3))
    m[..., 0, 0], m[..., 0, 1], m[..., 0, 2] = 1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)
    m[..., 1, 0], m[..., 1, 1], m[..., 1, 2] = 2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)
    m[..., 2, 0], m[..., 2, 1], m[..., 2, 2] = 2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)
    return m


def matrix_to_quat(m: np.ndarray) -> np.ndarray:
    """(…, 3, 3) rotation matrices → (…, 4) quaternions with w ≥ 0."""
    from scipy.spatial.transform import Rotation  # here: scipy.spatial costs a third of a second to import

    m = np.asarray(m, dtype=float)
    q = Rotation.from_matrix(m.reshape(-1, 3, 3)).as_quat()
    q[q[:, 3] < 0] *= -1
    return q.reshape(m.shape[:-2] + (4,))


def yaw_of(q: np.ndarray) -> np.ndarray:
    """Heading (rad, ENU: counter-clockwise from east) of (…, 4) body → world quaternions."""
    m = quat_to_matrix(q)
    return np.arctan2(m[..., 1, 0], m[..., 0, 0])


def transform_matrix(translation: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    """4 × 4 homogeneous matrix of a translation and a rotation, as an (x, y, z, w) quaternion or a 3 × 3 matrix."""
    rotation = np.asarray(rotation, float)
    out = np.eye(4)
    out[:3, :3] = rotation if rotation.shape == (3, 3) else quat_to_matrix(rotation)
    out[:3, 3] = translation
    return out


def project_to_camera(points: np.ndarray, world_from_cam: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, ...]:
    """(viewing vectors camera → point (N, 3), distances (N,), depths z (N,), pixel u, v (N,)) of world points in a
    pinhole camera (OpenCV axes: z forward, x right, y down); u, v are meaningless where z ≤ 0."""
    v = np.asarray(points, float) - world_from_cam[:3, 3]
    local = v @ world_from_cam[:3, :3]
    z = local[:, 2]
    safe = np.where(z > 1e-9, z, 1e-9)
    return v, np.linalg.norm(v, axis=1), z, K[0, 0] * local[:, 0] / safe + K[0, 2], K[1, 1] * local[:, 1] / safe + K[1, 2]


def apply_transform(m: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Points (N, 3) through the 4 × 4 transform m."""
    return p @ m[:3, :3].T + m[:3, 3]
