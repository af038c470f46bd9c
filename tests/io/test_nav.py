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
