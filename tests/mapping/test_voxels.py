"""The voxel map's algebra and traversal against hand values and a brute-force reference."""

from __future__ import annotations

import numpy as np
import pyoctomap
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from auvpost.io.exports import write_octomap_bt
from auvpost.mapping.errors import MappingError
from auvpost.mapping.store import load_map, save_map
from auvpost.mapping.voxels import LO_SCALE, REACH, SCAN_IDS, SensorModel, VoxelMap, logodds, traverse

STEP = 1.0 / LO_SCALE  # the map keeps log-odds in fixed point: each update is exact to one step

OCTOMAP = SensorModel.from_probabilities(0.7, 0.4, 0.1192, 0.971)


def brute_force_voxels(o, e, res):
    """Every voxel whose box the segment o → e passes through with positive length (slab test)."""
    lo = np.floor(np.minimum(o, e) / res).astype(int) - 1
    hi = np.floor(np.maximum(o, e) / res).astype(int) + 1
    d = e - o
    out = set()
    for i in range(lo[0], hi[0] + 1):
        for j in range(lo[1], hi[1] + 1):
            for k in range(lo[2], hi[2] + 1):
                bmin = np.array([i, j, k]) * res
                t0, t1 = 0.0, 1.0
                for a in range(3):
                    ta, tb = (bmin[a] - o[a]) / d[a], (bmin[a] + res - o[a]) / d[a]
                    t0, t1 = max(t0, min(ta, tb)), min(t1, max(ta, tb))
                if t1 > t0:
                    out.add((i, j, k))
    return out


coord = st.floats(-5.0, 5.0, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(st.tuples(coord, coord, coord), st.tuples(coord, coord, coord), st.sampled_from([0.1, 0.25, 0.37]))
def test_traversal_is_exact(o, e, res):
    o, e = np.array(o), np.array(e)
    # a ray exactly through a voxel edge or corner makes the crossed set ill-defined (ties in either method);
    # a fixed irrational nudge keeps the rays generic, as real beams are
    o = o + np.array([np.pi, np.e, np.sqrt(2)]) * 1e-7
    e = e + np.array([np.sqrt(3), np.sqrt(5), np.sqrt(7)]) * 1e-7
    got = traverse(o, e, res)
    visited = {tuple(int(c) for c in v) for v in got}
    assert len(visited) == len(got)  # no voxel twice
    assert visited == brute_force_voxels(o, e, res)


def test_log_odds_hand_values():
    assert OCTOMAP.hit == pytest.approx(0.8473, abs=1e-4)
    assert OCTOMAP.miss == pytest.approx(-0.4055, abs=1e-4)
    assert (OCTOMAP.lo, OCTOMAP.hi) == (pytest.approx(-2.0, abs=1e-3), pytest.approx(3.511, abs=1e-3))  # ALGORITHMS.md §1
    vm = VoxelMap(1.0, OCTOMAP)
    o, e = np.array([[0.5, 0.5, 0.5]]), np.array([[3.5, 0.5, 0.5]])
    for _ in range(2):  # two scans of one ray: voxels 0–2 missed twice, voxel 3 hit twice
        vm.integrate(o, e, np.array([True]), np.array([0, 1]))
    got = vm.lookup(np.array([[0, 0, 0], [2, 0, 0], [3, 0, 0], [4, 0, 0]]))
    np.testing.assert_allclose(got[:3], [2 * OCTOMAP.miss, 2 * OCTOMAP.miss, 2 * OCTOMAP.hit], atol=2 * STEP)
    assert np.isnan(got[3])
    for _ in range(10):  # clamping
        vm.integrate(o, e, np.array([True]), np.array([0, 1]))
    np.testing.assert_allclose(vm.lookup(np.array([[0, 0, 0], [3, 0, 0]])), [OCTOMAP.lo, OCTOMAP.hi], atol=STEP / 2)
    p = 1 / (1 + np.exp(-(OCTOMAP.hit + OCTOMAP.miss)))
    assert p == pytest.approx(0.7 * 0.4 / (0.7 * 0.4 + 0.3 * 0.6))  # Bayes' rule in probability form


def test_one_update_per_voxel_per_scan_and_hits_win():
    vm = VoxelMap(1.0, OCTOMAP)
    origins = np.array([[0.5, 0.5, 0.5]] * 3)
    ends = np.array([[5.5, 0.5, 0.5], [5.6, 0.6, 0.5], [2.5, 0.5, 0.5]])  # two rays through voxel 2, one ends there
    vm.integrate(origins, ends, np.array([True, True, True]), np.array([0, 3]))
    got = vm.lookup(np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [5, 0, 0]]))
    np.testing.assert_allclose(got, [OCTOMAP.miss, OCTOMAP.miss, OCTOMAP.hit, OCTOMAP.hit], atol=STEP)


def test_fans_of_beams_update_the_union_of_their_voxels_once_per_scan():
    """Scans of fanned beams (shared voxels near the origin, returns and clearing beams mixed) against a reference
    built from the brute-force voxel sets: per scan, +hit on return voxels, +miss on every other crossed voxel."""
    rng = np.random.default_rng(3)
    res, model = 0.25, SensorModel(1.0, -0.25, -100.0, 100.0)
    vm = VoxelMap(res, model, initial_blocks=2)
    expected: dict[tuple, float] = {}
    for _ in range(3):
        origin = rng.uniform(-1, 1, 3) + np.array([np.pi, np.e, np.sqrt(2)]) * 1e-7
        angles = np.sort(rng.uniform(-1.1, 1.1, 40))
        ranges = rng.uniform(0.05, 4.0, 40)  # some beams end in the voxel they start in
        ends = origin + ranges[:, None] * np.column_stack([np.sin(angles), 0.3 * np.sin(3 * angles), -np.cos(angles)])
        hits = rng.random(40) < 0.8
        vm.integrate(np.tile(origin, (40, 1)), ends, hits, np.array([0, 40]))
        hit_voxels = {tuple(np.floor(e / res).astype(int)) for e, h in zip(ends, hits) if h}
        crossed = set().union(*(brute_force_voxels(origin, e, res) for e in ends)) - hit_voxels
        for v in hit_voxels:
            expected[v] = min(expected.get(v, 0.0) + model.hit, model.hi)
        for v in crossed:
            expected[v] = max(expected.get(v, 0.0) + model.miss, model.lo)
    ijk, lo = vm.known_voxels()
    got = {tuple(int(c) for c in v): float(x) for v, x in zip(ijk, lo)}
    assert got.keys() == expected.keys()
    np.testing.assert_allclose([got[v] for v in expected], list(expected.values()), atol=3 * STEP)


def test_scan_ids_wrap_without_losing_updates():
    vm = VoxelMap(1.0, SensorModel(0.1, -0.1, -1e3, 1e3), initial_blocks=8)
    vm._scan_id = SCAN_IDS - 2  # three scans before the ids run out
    o, e = np.array([[0.5, 0.5, 0.5]] * 6), np.array([[2.5, 0.5, 0.5]] * 6)
    vm.integrate(o, e, np.ones(6, bool), np.arange(7))  # six scans of one ray each, across the wrap
    np.testing.assert_allclose(vm.lookup(np.array([[0, 0, 0], [2, 0, 0]])), [-0.6, 0.6], atol=6 * STEP)


def test_growth_resumes_without_double_counting():
    rng = np.random.default_rng(0)
    o = rng.uniform(-20, 20, (3000, 3))
    e = o + rng.normal(0, 5, (3000, 3))
    starts = np.arange(0, 3001, 100)
    small = VoxelMap(0.2, OCTOMAP, initial_blocks=2)
    big = VoxelMap(0.2, OCTOMAP, initial_blocks=100_000)
    for vm in (small, big):
        vm.integrate(o, e, np.ones(3000, bool), starts)
    a, b = small.known_voxels(), big.known_voxels()
    order_a, order_b = np.lexsort(a[0].T), np.lexsort(b[0].T)
    np.testing.assert_array_equal(a[0][order_a], b[0][order_b])
    np.testing.assert_array_equal(a[1][order_a], b[1][order_b])


def test_map_file_and_octomap_export_round_trip(tmp_path):
    rng = np.random.default_rng(1)
    vm = VoxelMap(0.1, OCTOMAP)
    o = np.tile([0.0, 0.0, 5.0], (500, 1))
    e = np.column_stack([rng.uniform(-3, 3, 500), rng.uniform(-3, 3, 500), np.full(500, -1.0)])
    for _ in range(3):
        vm.integrate(o, e, np.ones(500, bool), np.array([0, 250, 500]))
    save_map(tmp_path / "voxels.npz", vm, frame="map")
    back, frame = load_map(tmp_path / "voxels.npz")
    assert frame == "map" and back.resolution == 0.1
    ijk, lo = vm.known_voxels()
    np.testing.assert_array_equal(back.lookup(ijk), lo)
    occupied = lo > logodds(0.5)
    write_octomap_bt(tmp_path / "map.bt", vm.octree_leaves(logodds(0.5)), 0.1)
    tree = pyoctomap.OcTree(0.1)
    assert tree.readBinary(str(tmp_path / "map.bt"))
    centers = vm.centers(ijk)
    states = [tree.isNodeOccupied(tree.search(tuple(c))) for c in centers[::7]]
    assert states == occupied[::7].tolist()
    assert tree.search((50.0, 50.0, 50.0)) is None  # never observed: unknown in OctoMap too


def test_beams_beyond_the_reach_of_the_packed_coordinates_are_refused():
    vm = VoxelMap(0.1, OCTOMAP, initial_blocks=8)
    far = REACH * 0.1 + 1.0
    with pytest.raises(MappingError, match="farther than"):
        vm.integrate(np.array([[0.0, 0.0, 0.0]]), np.array([[far, 0.0, 0.0]]), np.array([True]), np.array([0, 1]))
    assert np.isnan(vm.lookup(np.array([[REACH + 5, 0, 0], [-REACH - 5, 0, 0]]))).all()


def test_occupied_voxels_and_octree_leaves_list_the_known_voxels(tmp_path):
    rng = np.random.default_rng(3)
    vm = VoxelMap(0.1, OCTOMAP)
    o = np.tile([0.0, 0.0, 3.0], (400, 1))
    e = np.column_stack([rng.uniform(-2, 2, 400), rng.uniform(-2, 2, 400), rng.uniform(-1.2, -0.8, 400)])
    for _ in range(2):
        vm.integrate(o, e, rng.random(400) < 0.9, np.array([0, 200, 400]))
    ijk, lo = vm.known_voxels()
    threshold = logodds(0.6)
    occ_ijk, occ_lo = vm.occupied_voxels(threshold)
    above = lo > threshold
    assert 0 < len(occ_ijk) < len(ijk) and vm.known_count == len(ijk)
    assert {tuple(v) for v in occ_ijk} == {tuple(v) for v in ijk[above]}
    np.testing.assert_array_equal(np.sort(occ_lo), np.sort(lo[above]))
    leaves = vm.octree_leaves(threshold)
    assert len(leaves) == len(ijk) and np.all(np.diff(leaves >> np.uint64(2)) > 0)  # sorted, unique: no sort needed
    assert np.count_nonzero((leaves & np.uint64(3)) == 2) == len(occ_ijk)  # occupied leaves


def test_a_uniform_octant_is_pruned_to_one_leaf_in_the_bt(tmp_path):
    vm = VoxelMap(0.1, OCTOMAP)
    cube = np.stack(np.meshgrid(*[np.arange(16)] * 3, indexing="ij"), -1).reshape(-1, 3)  # one block, all free
    lo = np.full(len(cube), -0.4, np.float32)
    lo[0] = 0.9  # one occupied voxel in the corner
    vm = VoxelMap.from_voxels(0.1, OCTOMAP, cube, lo)
    write_octomap_bt(tmp_path / "map.bt", vm.octree_leaves(0.0), 0.1)
    size = int(next(ln for ln in (tmp_path / "map.bt").read_bytes().split(b"\n") if ln.startswith(b"size")).split()[1])
    # 16 inner nodes down to the corner voxel, beside the branch 7 pruned free octants at each of the block's
    # three upper levels, and the corner's 8 voxels: 45 nodes for 4096 voxels
    assert size == 16 + 3 * 7 + 8
    tree = pyoctomap.OcTree(0.1)
    assert tree.readBinary(str(tmp_path / "map.bt"))
    assert tree.isNodeOccupied(tree.search((0.05, 0.05, 0.05)))
    assert not tree.isNodeOccupied(tree.search((1.55, 1.55, 1.55))) and not tree.isNodeOccupied(tree.search((0.15, 0.05, 0.05)))
