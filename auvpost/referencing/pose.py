"""Rigid fit of identified CPs: Kabsch / Umeyama, then a refinement weighted by the stereo covariances,
and the pose covariance. The fitted H maps the cloud's (camera) frame into the model's (object) frame."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from auvpost.geometry import transform_matrix
from auvpost.referencing.errors import ReferencingError

MIN_SPREAD = 1e-3  # the second principal spread over the first below this: points too close to a line


@dataclass(frozen=True)
class Pose:
    R: np.ndarray  # (3, 3): p_object = R · c_camera + t
    t: np.ndarray  # (3,)
    cov: np.ndarray  # (6, 6) of (rotation vector δ of R ← exp([δ]×) R, t), in the object frame
    rms: float  # m, RMS of the residuals
    whitened: np.ndarray  # (K,) rᵀ (R Σ Rᵀ)⁻¹ r of each residual: their sum is the fit's χ²

    @property
    def matrix(self) -> np.ndarray:
        """4 × 4: object ← cloud frame."""
        return transform_matrix(self.t, self.R)


def skew(v: np.ndarray) -> np.ndarray:
    """[v]× of one vector (3,) or of many (…, 3)."""
    x, y, z = np.moveaxis(v, -1, 0)
    zero = np.zeros_like(x)
    return np.stack([np.stack([zero, -z, y], -1), np.stack([z, zero, -x], -1), np.stack([-y, x, zero], -1)], -2)


def kabsch(src: np.ndarray, dst: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """R, t minimising Σ ||dst − (R src + t)||² (proper rotation)."""
    cs, cd = src.mean(0), dst.mean(0)
    h = (src - cs).T @ (dst - cd)
    u, _, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(vt.T @ u.T))
    r = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    return r, cd - r @ cs


def check_geometry(points: np.ndarray) -> None:
    """Reject sets that cannot fix a pose: fewer than 3 points, or nearly on a line."""
    if len(points) < 3:
        raise ReferencingError(f"{len(points)} identified points; a pose needs at least 3")
    s = np.linalg.svd(points - points.mean(0), compute_uv=False)
    if s[0] <= 0 or s[1] / s[0] < MIN_SPREAD:
        raise ReferencingError("identified points are (nearly) collinear; the pose is undetermined about their line")


def fit_rigid(model: np.ndarray, cloud: np.ndarray, cov: np.ndarray | None = None, *, sigma: float = 0.01,
              iterations: int = 8) -> Pose:
    """H with model ≈ H(cloud). With cov (K, 3, 3) the residuals are whitened by R Σ Rᵀ (Gauss–Newton);
    without, every point has isotropic σ. Raises ReferencingError for degenerate sets."""
    model, cloud = np.asarray(model, float), np.asarray(cloud, float)
    check_geometry(cloud)
    r, t = kabsch(cloud, model)
    covs = cov if cov is not None else np.broadcast_to(np.eye(3) * sigma ** 2, (len(cloud), 3, 3))
    def linearised(r, t):
        """Residuals, and the normal equations of the residuals' linearisation in (δ, Δt):
        res(δ, Δt) ≈ res + [R c]× δ − Δt for R ← exp([δ]×) R, t ← t + Δt."""
        rc = cloud @ r.T
        res = model - (rc + t)
        w = np.linalg.inv(r @ covs @ r.T)  # information of each residual
        jac = np.concatenate([skew(rc), -np.broadcast_to(np.eye(3), (len(cloud), 3, 3))], axis=2)
        jtw = np.einsum("kai,kab->kib", jac, w)
        return res, w, np.einsum("kib,kbj->ij", jtw, jac), np.einsum("kib,kb->i", jtw, res)

    for _ in range(iterations if cov is not None else 0):  # Kabsch is already optimal for isotropic noise
        _, _, normal, grad = linearised(r, t)
        step = -np.linalg.solve(normal, grad)
        r = Rotation.from_rotvec(step[:3]).as_matrix() @ r
        t = t + step[3:]
        if np.linalg.norm(step) < 1e-12:
            break
    res, w, normal, _ = linearised(r, t)
    return Pose(r, t, np.linalg.inv(normal), float(np.sqrt(np.mean(np.sum(res ** 2, axis=1)))),
                np.einsum("ka,kab,kb->k", res, w, res))
