"""Navigation interpolation: linear position, slerp orientation, never extrapolated."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from auvpost.geometry import quat_to_matrix, yaw_of
from auvpost.io.errors import IngestError
from auvpost.io.nav import GapPolicy, NavTrack
from auvpost.io.records import NavSample


def _track(yaws_deg, times, max_gap=1.0):
    samples = [NavSample(t, np.array([t * 2.0, -t, 5.0]), np.array([0, 0, np.sin(np.deg2rad(y) / 2), np.cos(np.deg2rad(y) / 2)]),
                         None, "map") for t, y in zip(times, yaws_deg)]
    return NavTrack.from_samples(samples, max_gap=max_gap)


def test_linear_and_slerp_hand_values():
    track = _track([0.0, 90.0, 350.0], [0.0, 1.0, 2.0])
    pos, quat, ok = track.interpolate(np.array([0.25, 1.5]))
    np.testing.assert_allclose(pos, [[0.5, -0.25, 5.0], [3.0, -1.5, 5.0]])
    np.testing.assert_allclose(np.rad2deg(yaw_of(quat)), [22.5, 40.0])  # 90 → 350 goes the short way, via 40
    assert ok.all()


def test_outside_coverage_is_an_error_or_a_skip():
    track = _track([0.0, 0.0], [10.0, 11.0])
    with pytest.raises(IngestError, match="no navigation"):
        track.interpolate(np.array([9.99]))
    pos, _, ok = track.interpolate(np.array([9.99, 10.5, 11.01]), policy=GapPolicy.SKIP)
    assert ok.tolist() == [False, True, False]
    assert np.isnan(pos[0]).all() and np.isnan(pos[2]).all()


@settings(max_examples=50, deadline=None)
@given(st.floats(0.0, 1.0), st.floats(-179.0, 179.0), st.floats(-179.0, 179.0))
def test_slerp_stays_on_the_arc(u, a, b):
    track = _track([a, b], [0.0, 1.0])
    _, quat, _ = track.interpolate(np.array([u]))
    assert np.linalg.norm(quat[0]) == pytest.approx(1.0)
    d = (b - a + 180.0) % 360.0 - 180.0
    expected = np.deg2rad(a + u * d)
    got = yaw_of(quat)[0]
    assert np.angle(np.exp(1j * (got - expected))) == pytest.approx(0.0, abs=1e-9)
    np.testing.assert_allclose(quat_to_matrix(quat[0])[2], [0, 0, 1], atol=1e-12)


def test_a_gap_longer_than_max_gap_is_not_bridged_but_its_samples_are_covered():
    track = _track([0.0, 10.0, 20.0, 30.0], [0.0, 0.5, 3.0, 3.5], max_gap=1.0)
    t = np.array([0.25, 0.5, 1.0, 2.9, 3.0, 3.25])
    pos, quat, ok = track.interpolate(t, policy=GapPolicy.SKIP)
    assert ok.tolist() == [True, True, False, False, True, True]
    np.testing.assert_allclose(pos[ok][:, 0], 2.0 * t[ok])  # x = 2 t at every covered time
    assert np.isnan(quat[~ok]).all()
    assert track.covered(t).tolist() == ok.tolist()


def test_general_rotations_match_scipys_slerp():
    """Any attitudes (roll, pitch and yaw), consecutive samples written in either quaternion sign, at random
    times: the same rotations as scipy's Slerp, an independent implementation."""
    from scipy.spatial.transform import Rotation, Slerp

    rng = np.random.default_rng(3)
    times = np.cumsum(rng.uniform(0.05, 0.2, 40))
    rotations = Rotation.from_rotvec(np.cumsum(rng.normal(0.0, 0.2, (40, 3)), axis=0))
    quats = rotations.as_quat() * rng.choice([-1.0, 1.0], (40, 1))  # q and -q are one rotation
    track = NavTrack(times, rng.normal(size=(40, 3)), quats, np.full((40, 6, 6), np.nan), max_gap=1.0)
    t = rng.uniform(times[0], times[-1], 500)
    _, quat, ok = track.interpolate(t)
    assert ok.all()
    expected = Slerp(times, rotations)(t)
    angle = (Rotation.from_quat(quat) * expected.inv()).magnitude()
    assert angle.max() < 1e-9
