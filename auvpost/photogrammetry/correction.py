"""Underwater image correction for matching and texture: grey-world white balance, then CLAHE on the lightness."""

from __future__ import annotations

import cv2
import numpy as np


def correct(bgr: np.ndarray, clip: float = 2.0) -> np.ndarray:
    """Grey-world balance (each channel scaled to the mean grey) and contrast-limited histogram equalisation of L*."""
    img = bgr.astype(np.float32)
    if img.ndim == 3:
        means = img.reshape(-1, 3).mean(axis=0)
        img *= means.mean() / np.maximum(means, 1e-3)
    img = np.clip(img, 0, 255).astype(np.uint8)
    clahe = cv2.createCLAHE(clipLimit=clip, tileGridSize=(8, 8))
    if img.ndim == 2:
        return clahe.apply(img)
    lab = cv2.cvtColor(img, cv2.COLOR_BGR2LAB)
    lab[..., 0] = clahe.apply(lab[..., 0])
    return cv2.cvtColor(lab, cv2.COLOR_LAB2BGR)


def sharpness(bgr: np.ndarray) -> tuple[float, float]:
    """(variance of the Laplacian, grey-level σ) of an image: blur and emptiness measures."""
    grey = cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY) if bgr.ndim == 3 else bgr
    return float(cv2.Laplacian(grey, cv2.CV_64F).var()), float(grey.std())
