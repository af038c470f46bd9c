"""The NBV loop's parts on a synthetic grid: the band its views are sampled in, and the offline prediction of a
scan against a structure whose sides the map has not seen."""

from __future__ import annotations

import numpy as np

from auvpost.planning.config import PlanConfig
from auvpost.planning.scan import (FREE, OCCUPIED, PREDICTED, PREDICTED_SIDE, UNKNOWN, NextBestView, ScanGrid,
                                   View, predicted_observer)


def _block_grid() -> ScanGrid:
    """A 40 × 40 × 20 grid of 0.5 m voxels: free water, a seabed layer, and a 6 × 6 × 4 m block seen only from
    above (its top occupied, its sides and inside unknown)."""
    state = np.full((40, 40, 20), FREE, np.int8)
    state[:, :, 0] = OCCUPIED
    state[14:26, 14:26, 1:9] = UNKNOWN
    state[14:26, 14:26, 9] = OCCUPIED
    grid = ScanGrid(state, np.zeros(3), 0.5)
    grid.update_clearance()
    return grid


def _nbv(grid: ScanGrid, **scan) -> NextBestView:
    cfg = PlanConfig()
    for key, value in {"safety_distance": 3.0, **scan}.items():
        setattr(cfg.scan, key, value)
    return NextBestView(grid, np.array([[10.0, 10.0, 2.5]]), cfg, ground_z=1.0)


def test_views_are_sampled_in_the_band_first():
    grid = _block_grid()
    nbv = _nbv(grid, band=1.5)
    near = np.array([p for p, _, _ in nbv.candidates(band=True)])
    anywhere = np.array([p for p, _, _ in nbv.candidates(band=False)])
    c_near, c_any = grid.clearance_at(near), grid.clearance_at(anywhere)
    assert len(near) == len(anywhere) == nbv.config.scan.candidates
    assert c_near.min() >= 3.5 and c_near.max() <= 4.5
    assert c_any.max() > 6.0  # without the band, views far out in open water too


def test_a_predicted_scan_stops_at_the_structures_unseen_side():
    grid = _block_grid()
    nbv = _nbv(grid)
    eye = np.array([2.0, 10.0, 2.5])  # level with the block's side, looking along +x through it
    nbv.config.sensors.scanner_range = 30.0
    before = nbv.measure(eye, 0.0, 0.0)
    predicted_observer(nbv)(View(eye, 0.0, 0.0, 0.0, 0, 0))
    row = grid.state[:, 20, 5]
    side = np.flatnonzero(row == PREDICTED_SIDE)
    assert side.tolist() == [14]  # the block's near face, where the real scan would meet it
    assert np.all(row[15:26] == UNKNOWN)  # its inside and far face stay unknown
    assert not np.any(grid.state == PREDICTED)  # the water in front was already free
    # the same view again reveals nothing: its rays stop at the predicted side
    assert before[0] > 0 and nbv.measure(eye, 0.0, 0.0)[0] == 0
    # from the far side the block's inside still counts as unknown (its far face is unseen)
    assert nbv.measure(np.array([18.0, 10.0, 2.5]), np.pi, 0.0)[0] > 0
