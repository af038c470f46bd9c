"""The audit's rule for a wrong identification: an angle off the true CP's direction, so that the same physical
offset counts the same on a coarse and a fine rig; depth errors are the stereo's, not wrong identifications."""

from __future__ import annotations

import numpy as np
import pytest

from auvpost.referencing.audit import wrong_identification


def _camera(width: int, height: int, hfov_deg: float = 70.0) -> np.ndarray:
    f = width / 2 / np.tan(np.radians(hfov_deg / 2))
    return np.array([[f, 0, width / 2], [0, f, height / 2], [0, 0, 1.0]])


@pytest.mark.parametrize("width, height", [(640, 480), (1280, 960)])
def test_an_offset_counts_by_its_angle_on_every_rig(width, height):
    K = _camera(width, height)
    cp = np.array([0.2, -0.1, 4.0])
    assert not wrong_identification(K, cp + [0.02, 0.0, 0.0], cp, 0.8)  # 5 mrad: the CP, localised 2 cm off
    assert wrong_identification(K, cp + [0.0, 0.03, 0.0], cp, 0.8)  # 7.5 mrad: another feature beside it
    assert not wrong_identification(K, cp * 1.04, cp, 0.8)  # 16 cm along the ray: a depth error


def test_the_default_rig_keeps_its_three_pixels():
    K = _camera(640, 480)
    cp = np.array([0.0, 0.0, 3.0])
    pixel = 3.0 / K[0, 0] * cp[2]  # m at the CP's range per 3 px
    assert not wrong_identification(K, cp + [0.97 * pixel, 0, 0], cp, 0.8)
    assert wrong_identification(K, cp + [1.03 * pixel, 0, 0], cp, 0.8)


def test_a_point_nearer_to_another_cp_is_wrong_whatever_its_angle():
    K = _camera(640, 480)
    cp = np.array([0.0, 0.0, 3.0])
    assert wrong_identification(K, cp * 1.2, cp, 0.8)  # 0.6 m along the ray, more than half the 0.8 m to the next CP
